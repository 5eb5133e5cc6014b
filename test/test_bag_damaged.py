"""Damaged recordings: cut short, torn chunks, no metadata.yaml; through the reader and analyze."""

from __future__ import annotations

import shutil
import sqlite3
import struct
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from test_bag_reader import FIXTURE_BAGS, QOS_VOLATILE, joint_state, storage_file, write_bag
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.bag.salvage import SalvagedStorage
from tractor_pitch_ros.bag.salvage_mcap import McapScan
from tractor_pitch_ros.bag.salvage_sqlite import Sqlite3Scan
from tractor_pitch_ros.cli import main
from tractor_pitch_ros.core.errors import BagError, DamagedBagError

try:
    from compression import zstd  # Python >= 3.14
except ImportError:
    from backports import zstd

SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
EPOCH_NS = 1_765_000_000_000_000_000  # a Unix-epoch stamp of December 2025, as recorders write


@pytest.fixture(scope='module')
def sim_bags(tmp_path_factory) -> dict[str, Path]:
    """One simulated bag folder per storage (the default braking run, topics /imu, ...)."""
    bags = {}
    for storage in SUFFIX:
        out = tmp_path_factory.mktemp(storage)
        assert main(['simulate', '--out', str(out), '--storage', storage]) == 0
        bags[storage] = out / 'bag'
    return bags


def storage_of(folder: Path) -> Path:
    return next(p for p in folder.iterdir() if p.suffix in ('.mcap', '.db3'))


def all_messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open_bag(path) as bag:
        return [(topic, t, raw) for topic, _, t, raw in bag.messages()]


def cut_copy(source: Path, target: Path, size: int) -> Path:
    target.write_bytes(source.read_bytes()[:size])
    return target


def ends_mcap(path: Path) -> list[int]:
    """Where each message's bytes end in an uncompressed mcap, found from rosbags' reading."""
    data, ends, pos = path.read_bytes(), [], 0
    with Reader(path) as reader:
        for _conn, _t, raw in reader.messages():
            pos = data.index(raw, pos)
            ends.append(pos + len(raw))
    return ends


def ends_sqlite(path: Path) -> list[int]:
    """Where the page of each message ends, from SQLite's own page accounting (dbstat)."""
    with sqlite3.connect(f'file:{path}?mode=ro&immutable=1', uri=True) as db:
        page_size = db.execute('PRAGMA page_size').fetchone()[0]
        rows = db.execute("SELECT pageno, ncell FROM dbstat WHERE name = 'messages' AND "
                          "pagetype = 'leaf' ORDER BY pageno").fetchall()
    return [pageno * page_size for pageno, ncell in rows for _ in range(ncell)]


# --- the scanners on whole files read what rosbags reads ---------------------------------

@pytest.mark.parametrize('bag', FIXTURE_BAGS)
def test_the_scanners_read_every_real_recorder_fixture_as_rosbags_does(bag):
    file = storage_file(bag)
    scan = McapScan(file) if file.suffix == '.mcap' else Sqlite3Scan(file)
    assert scan.damage is None
    storage = SalvagedStorage(scan)
    with Reader(file) as reader:
        expected = sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())
        topics = {c.topic: (c.msgtype, c.msgcount, c.msgdef, c.ext.offered_qos_profiles)
                  for c in reader.connections}
    got = sorted((c.topic, t, raw) for c, t, raw in storage.messages(storage.connections))
    assert got == expected
    assert {c.topic: (c.msgtype, c.msgcount, c.msgdef, c.ext.offered_qos_profiles)
            for c in storage.connections} == topics


@pytest.mark.parametrize('storage', SUFFIX)
def test_the_scanners_read_a_whole_simulated_bag_as_rosbags_does(sim_bags, storage):
    file = storage_of(sim_bags[storage])
    scan = McapScan(file) if storage == 'mcap' else Sqlite3Scan(file)
    assert scan.damage is None
    got = [(c.topic, t, raw) for c, t, raw in
           SalvagedStorage(scan).messages(SalvagedStorage(scan).connections)]
    assert got == all_messages(file)
    assert {c.topic for c in SalvagedStorage(scan).connections} == {
        '/wheel_torque', '/brake_torque', '/wheel_slip', '/ground_speed', '/imu'}


# --- cuts ----------------------------------------------------------------------------------

@pytest.mark.parametrize('storage', SUFFIX)
@pytest.mark.parametrize('fraction', [0.10, 0.50, 0.90, 0.99])
def test_a_cut_recording_yields_every_message_wholly_before_the_cut(sim_bags, tmp_path,
                                                                    storage, fraction):
    intact = storage_of(sim_bags[storage])
    size = int(intact.stat().st_size * fraction)
    cut = cut_copy(intact, tmp_path / f'cut{SUFFIX[storage]}', size)
    ends = ends_mcap(intact) if storage == 'mcap' else ends_sqlite(intact)
    expected = sum(1 for end in ends if end <= size)
    with open_bag(cut) as bag:
        got = [(topic, t, raw) for topic, _, t, raw in bag.messages()]
        (damage,) = bag.damage
        assert bag.message_count == len(got)
        assert sum(info.count for info in bag.topics.values()) == len(got)
        report = bag.damage_report()
    assert len(got) == expected
    assert got == all_messages(intact)[:expected]
    assert damage.offset <= size == damage.size and damage.recovered == expected
    assert damage.last_ns == got[-1][1]
    assert 'cut short' in damage.problem
    assert f'{expected} complete messages recovered' in report and '\n' not in report
    with pytest.raises(DamagedBagError, match=r'damaged recording .*\(--strict refuses'):
        open_bag(cut, strict=True)


def rechunk(source: Path, target: Path, compression: str) -> list[tuple[int, int]]:
    """
    Copy an uncompressed mcap with its chunks compressed, up to its DataEnd (no summary).

    Returns, per chunk record, its start and end offset and the messages up to its end.
    """
    data = source.read_bytes()
    out = bytearray(data[:8])
    compress = {'zstd': zstd.compress, 'lz4': lz4.frame.compress}[compression]
    pos, boundaries, messages = 8, [], 0
    while True:
        op, length = struct.unpack_from('<BQ', data, pos)
        content = data[pos + 9:pos + 9 + length]
        pos += 9 + length
        if op == 0x0F:
            break
        start = len(out)
        if op == 0x06:
            head = content[:28]
            (name_size,) = struct.unpack_from('<I', content, 28)
            records = content[28 + 4 + name_size + 8:]
            messages += sum(1 for _ in _inner_messages(records))
            packed = compress(records)
            name = compression.encode()
            content = (head + struct.pack('<I', len(name)) + name
                       + struct.pack('<Q', len(packed)) + packed)
        out += struct.pack('<BQ', op, len(content)) + content
        if op == 0x06:
            boundaries.append((start, len(out), messages))
    target.write_bytes(bytes(out))
    return boundaries


def _inner_messages(records: bytes):
    pos = 0
    while pos < len(records):
        op, length = struct.unpack_from('<BQ', records, pos)
        if op == 0x05:
            yield pos
        pos += 9 + length


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_compressed_chunks_are_read_and_a_torn_one_as_far_as_it_decodes(
        sim_bags, tmp_path, compression):
    intact = storage_of(sim_bags['mcap'])
    every = all_messages(intact)
    whole = tmp_path / 'no_summary.mcap'
    boundaries = rechunk(intact, whole, compression)
    assert len(boundaries) >= 2
    with open_bag(whole) as bag:  # no summary, no footer: every message, and the damage said
        assert [(t, d, r) for t, _, d, r in bag.messages()] == every
        assert bag.damage[0].offset == whole.stat().st_size
    (_, _, before), (start, end, through) = boundaries[:2]
    cut = cut_copy(whole, tmp_path / 'cut.mcap', (start + end) // 2)
    with open_bag(cut) as bag:
        got = [(t, d, r) for t, _, d, r in bag.messages()]
        assert bag.damage[0].offset == start  # a compressed chunk is torn as a whole
    assert before <= len(got) < through
    assert got == every[:len(got)]


@pytest.mark.parametrize('missing', [1, 100, 4095])
def test_an_sqlite3_file_cut_inside_its_last_page_is_damaged_not_zero_filled(
        sim_bags, tmp_path, missing):
    intact = storage_of(sim_bags['sqlite3'])
    size = intact.stat().st_size - missing
    ends = ends_sqlite(intact)
    with open_bag(cut_copy(intact, tmp_path / 'cut.db3', size)) as bag:
        got = [(t, d, r) for t, _, d, r in bag.messages()]
        (damage,) = bag.damage
    assert got == all_messages(intact)[:sum(1 for end in ends if end <= size)]
    pages = (size + missing) // 4096  # simulate's bags use SQLite's default page size
    assert damage.problem == f'cut short, 1 of {pages} pages missing'


def test_a_torn_uncompressed_chunk_gives_the_byte_of_its_first_torn_message(
        sim_bags, tmp_path):
    intact = storage_of(sim_bags['mcap'])
    ends = ends_mcap(intact)
    size = ends[99] + 10  # ten bytes into the 101st message record (or the index after it)
    with open_bag(cut_copy(intact, tmp_path / 'cut.mcap', size)) as bag:
        assert bag.message_count == 100
        (damage,) = bag.damage
    assert ends[99] <= damage.offset < size


# --- folders without metadata.yaml ---------------------------------------------------------

@pytest.mark.parametrize('storage', SUFFIX)
def test_a_folder_without_metadata_is_read_from_its_storage_file(sim_bags, tmp_path, storage):
    folder = tmp_path / 'bag'
    shutil.copytree(sim_bags[storage], folder)
    (folder / 'metadata.yaml').unlink()
    with open_bag(folder) as bag:
        assert bag.storage == storage
        assert [(t, d, r) for t, _, d, r in bag.messages()] == all_messages(sim_bags[storage])
        (damage,) = bag.damage
    assert 'no metadata.yaml' in damage.problem and damage.offset is None
    with pytest.raises(DamagedBagError, match='no metadata.yaml'):
        open_bag(folder, strict=True)
    file = storage_of(folder)
    file.write_bytes(file.read_bytes()[:file.stat().st_size // 2])  # and cut short too
    with open_bag(folder) as bag:
        problems = [d.problem for d in bag.damage]
        assert 0 < bag.message_count < len(all_messages(sim_bags[storage]))
    assert 'no metadata.yaml' in problems[0] and 'cut short' in problems[1]


def test_a_folder_with_a_truncated_metadata_yaml_is_read_from_its_storage_file(
        sim_bags, tmp_path):
    folder = tmp_path / 'bag'
    shutil.copytree(sim_bags['mcap'], folder)
    meta = folder / 'metadata.yaml'
    meta.write_text(meta.read_text()[:300])
    with open_bag(folder) as bag:
        assert bag.message_count == len(all_messages(sim_bags['mcap']))
        report = bag.damage_report()
    assert 'metadata.yaml unusable' in report and '\n' not in report


# --- real recorder bags: absolute names, Unix-epoch stamps ---------------------------------

@pytest.mark.parametrize('storage', SUFFIX)
def test_a_cut_recording_with_epoch_stamps_and_absolute_names(tmp_path, storage):
    stamps = EPOCH_NS + np.arange(3000) * 2_000_000
    messages = [(int(t), joint_state(int(t), [1.0, 2.0, 3.0, float(k)]))
                for k, t in enumerate(stamps)]
    folder = write_bag(tmp_path / 'rec', {
        '/wheel_torque': ('sensor_msgs/msg/JointState', messages, QOS_VOLATILE)},
        storage=storage)
    file = storage_of(folder)
    (folder / 'metadata.yaml').unlink()
    file.write_bytes(file.read_bytes()[:file.stat().st_size * 2 // 3])
    with open_bag(folder) as bag:
        got = list(bag.messages())
        assert list(bag.topics) == ['/wheel_torque']
        assert bag.start_ns == EPOCH_NS
        report = bag.damage_report()
    assert 1500 < len(got) < 3000
    assert [(t, raw) for _, _, t, raw in got] == messages[:len(got)]
    assert f'stamp {got[-1][2]} ns' in report


@pytest.mark.parametrize('bag', ['mcap_talker', 'sqlite3_talker'])
def test_a_cut_real_recorder_fixture_yields_its_first_messages(tmp_path, bag):
    file = storage_file(bag)
    intact = all_messages(file)
    cut = cut_copy(file, tmp_path / file.name, file.stat().st_size * 3 // 4)
    try:
        got = all_messages(cut)
    except BagError as err:  # a cut may leave no complete message: then it says so
        assert 'no complete message before the damage' in str(err)
        return
    assert got and set(got) <= set(intact)


# --- analyze -------------------------------------------------------------------------------

@pytest.mark.parametrize('storage', SUFFIX)
def test_analyze_reports_the_damage_and_writes_the_estimates_before_it(
        sim_bags, tmp_path, capfd, storage):
    # capfd: the damage line comes from the reader process (--jobs 2), on the shared stderr.
    intact = storage_of(sim_bags[storage])
    cut = cut_copy(intact, tmp_path / f'cut{SUFFIX[storage]}', intact.stat().st_size // 2)
    out = tmp_path / 'estimates.csv'
    capfd.readouterr()
    assert main(['analyze', str(cut), '--out', str(out), '--no-progress']) == 0
    err = capfd.readouterr().err.strip().splitlines()
    (line,) = [x for x in err if 'damaged recording' in x]
    assert line.startswith(f'analyze: bag {cut}: damaged recording (cut{SUFFIX[storage]}: '
                           f'cut short')
    assert 'complete messages recovered' in line and 'after the first message' in line
    rows = out.read_text().splitlines()
    header = rows[0].split(',')
    times = np.array([float(r.split(',')[header.index('time_s')]) for r in rows[1:]])
    with open_bag(cut) as bag:
        span_s = bag.duration_ns / 1e9
    assert len(rows) > 1000 and times[-1] - times[0] == pytest.approx(span_s, abs=0.02)

    out.unlink()
    assert main(['analyze', str(cut), '--out', str(out), '--strict']) == 2
    err = capfd.readouterr().err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert '--strict refuses damaged recordings' in err and not out.exists()


def _bad_inputs(tmp_path: Path, sim_bags: dict[str, Path]) -> dict[str, tuple[Path, str]]:
    mcap, db3 = storage_of(sim_bags['mcap']), storage_of(sim_bags['sqlite3'])
    unknown = tmp_path / 'unknown'
    shutil.copytree(sim_bags['mcap'], unknown)
    meta = unknown / 'metadata.yaml'
    meta.write_text(meta.read_text().replace('storage_identifier: mcap',
                                             'storage_identifier: foo')
                    .replace('bag.mcap', 'bag.foo'))
    (unknown / 'bag.mcap').rename(unknown / 'bag.foo')
    (tmp_path / 'garbage.mcap').write_bytes(np.random.default_rng(3).bytes(5000))
    (tmp_path / 'garbage.db3').write_bytes(np.random.default_rng(4).bytes(5000))
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'empty.db3').write_bytes(b'')
    (tmp_path / 'recording.bag').write_bytes(b'#ROSBAG V2.0\n')
    return {
        'mcap magic': (cut_copy(mcap, tmp_path / 'magic.mcap', 5),
                       'cut short inside the mcap magic'),
        'mcap header': (cut_copy(mcap, tmp_path / 'header.mcap', 30),
                        r'no complete message before the damage \(damage at byte 8: cut short '
                        r'inside a Header record\)'),
        'sqlite3 header': (cut_copy(db3, tmp_path / 'header.db3', 50),
                           'cut short inside the sqlite3 header'),
        'sqlite3 first page': (cut_copy(db3, tmp_path / 'page.db3', 4096),
                               'no complete message before the damage'),
        'empty mcap': (tmp_path / 'empty.mcap', r'empty file \(0 bytes\)'),
        'empty db3': (tmp_path / 'empty.db3', r'empty file \(0 bytes\)'),
        'garbage mcap': (tmp_path / 'garbage.mcap', 'not an mcap file'),
        'garbage db3': (tmp_path / 'garbage.db3', 'not an sqlite3 database'),
        'unknown storage': (unknown, "no .mcap or .db3 storage file .*'foo'"),
        'ros1 bag': (tmp_path / 'recording.bag', 'not a rosbag2 bag'),
    }


CASES = ('mcap magic', 'mcap header', 'sqlite3 header', 'sqlite3 first page', 'empty mcap',
         'empty db3', 'garbage mcap', 'garbage db3', 'unknown storage', 'ros1 bag')


@pytest.mark.parametrize('case', CASES)
def test_what_cannot_be_salvaged_is_one_clear_line_and_exit_2(sim_bags, tmp_path, capsys,
                                                              case):
    path, message = _bad_inputs(tmp_path, sim_bags)[case]
    with pytest.raises(BagError, match=message):
        open_bag(path)
    capsys.readouterr()
    assert main(['analyze', str(path), '--out', str(tmp_path / 'x.csv')]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert err.startswith(f'tractor-pitch analyze: error: bag {path}')
