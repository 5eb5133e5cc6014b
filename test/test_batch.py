"""
``tractor-pitch batch`` end to end on a real Dask LocalCluster of 2 worker processes.

A small fleet of simulated bags (mcap and sqlite3, braking and traction, one with its own
config.yaml) plus recordings that must fail (a truncated bag, a bag with none of the input
topics, an input topic of an unknown type, a file that is no database): the failures get
their rows and the others their events; a second start skips what is complete, --force
does it again on a running cluster given by its scheduler's address.
"""

import csv
import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip('distributed')
pq = pytest.importorskip('pyarrow.parquet')

from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from tractor_pitch_ros.cli import main  # noqa: E402
from tractor_pitch_ros.config import shipped_config_path  # noqa: E402
from tractor_pitch_ros.fleet.analyze_adapter import ESTIMATES_CSV  # noqa: E402
from tractor_pitch_ros.fleet.store import DATASET_COLUMNS, MARKER  # noqa: E402

GOOD = {'brake/s1/bag': -0.5, 'brake/s2/bag': -0.5, 'traction/bag': 0.2,
        'own_config/bag': -0.5}
BAD = {
    'bad/truncated/bag': r'cannot be read \(truncated or corrupt\?\): no complete message '
                         r'before the damage',
    'bad/talker': 'none of the input topics',
    'bad/acme/bag': r'topic /imu \(imu\) has type acme_msgs/msg/Tick, expected sensor_msgs/',
    'bad/garbage.db3': 'not an sqlite3 database',
}
FIXTURES = Path(__file__).resolve().parents[2] / 'shared' / 'fixtures' / 'rosbag2'
if not FIXTURES.is_dir():  # a worktree under /work/wt
    FIXTURES = Path('/work/shared/fixtures/rosbag2')


def _talker(folder: Path) -> None:
    """Write a bag with one std_msgs/String topic, as the demo talker records."""
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/topic', 'std_msgs/msg/String', typestore=store)
        for k in range(3):
            message = store.types['std_msgs/msg/String'](data=f'Hello World: {k}')
            writer.write(conn, k * 10**9, store.serialize_cdr(message, conn.msgtype))


def _simulate(folder: Path, *extra: str) -> None:
    assert main(['simulate', '--out', str(folder), *extra]) == 0


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    """Write the fleet; return its folder and the SHA-256 of own_config/bag's config."""
    root = tmp_path_factory.mktemp('fleet')
    _simulate(root / 'brake' / 's1', '--seed', '1')
    _simulate(root / 'brake' / 's2', '--seed', '2', '--storage', 'sqlite3')
    _simulate(root / 'traction', '--seed', '3', '--manoeuvre', 'traction')
    _simulate(root / 'own_config', '--seed', '4')
    text = shipped_config_path().read_text().replace('pole_height_m: 0.45 ',
                                                     'pole_height_m: 0.60 ')
    (root / 'own_config' / 'config.yaml').write_text(text)
    shutil.copytree(root / 'brake' / 's1' / 'bag', root / 'bad' / 'truncated' / 'bag')
    storage = root / 'bad' / 'truncated' / 'bag' / 'bag.mcap'
    # Cut inside its first record: damaged beyond recovery (a later cut is salvaged).
    storage.write_bytes(storage.read_bytes()[:20])
    if FIXTURES.is_dir():  # a real recorder's bag (rosbag2 fixtures of shared/)
        shutil.copytree(FIXTURES / 'mcap_talker', root / 'bad' / 'talker')
    else:
        _talker(root / 'bad' / 'talker')
    with Writer(root / 'bad' / 'acme' / 'bag', version=9,
                storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/imu', 'acme_msgs/msg/Tick', msgdef='int32 count',
                                     rihs01='RIHS01_' + '0' * 64)
        for k in range(3):
            writer.write(conn, k * 1000, bytes([0, 1, 0, 0, k, 0, 0, 0]))
    rng = np.random.default_rng(16)
    (root / 'bad' / 'garbage.db3').write_bytes(rng.bytes(4096))
    return root, hashlib.sha256(text.encode()).hexdigest()


@pytest.fixture(scope='module')
def first_batch(fleet, tmp_path_factory):
    """Run a first batch over the fleet (2 local worker processes); its output folder."""
    out = tmp_path_factory.mktemp('out')
    assert main(['batch', str(fleet[0]), '--out', str(out), '--workers', '2',
                 '--no-progress']) == 0
    return out


def _assert_same_dataset(path, table):
    again = pq.read_table(path)
    assert again.column_names == table.column_names
    for name in table.column_names:  # NaN equals NaN here (alpha of a traction event)
        np.testing.assert_array_equal(again[name].to_numpy(), table[name].to_numpy())


def _markers(out):
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / 'runs').glob(f'*/{MARKER}')}


def test_every_good_recording_has_its_runs_folder_and_events(first_batch, fleet):
    table = pq.read_table(first_batch / 'events.parquet')
    assert table.column_names == list(DATASET_COLUMNS)
    rows = table.to_pylist()
    assert sorted({r['recording'] for r in rows}) == sorted(GOOD)
    for rec, accel in GOOD.items():
        mine = [r for r in rows if r['recording'] == rec]
        assert len(mine) == 1, mine  # one manoeuvre, one event
        assert mine[0]['kind'] == ('braking' if accel < 0 else 'traction')
        np.testing.assert_allclose(mine[0]['steady_accel_g'], accel, atol=0.02)
        np.testing.assert_allclose((mine[0]['end_stamp_ns'] - mine[0]['start_stamp_ns']) * 1e-9,
                                   mine[0]['duration_s'], atol=1e-6)
        assert (first_batch / 'runs' / rec.replace('/', '__') / ESTIMATES_CSV).is_file()
    shipped = hashlib.sha256(shipped_config_path().read_bytes()).hexdigest()
    by_rec = {r['recording']: r for r in rows}
    assert by_rec['own_config/bag']['config_sha256'] == fleet[1]
    assert by_rec['brake/s1/bag']['config_sha256'] == shipped
    # Eq. 28 with the higher actual pole of own_config: a larger anti-dive percentage.
    own, paper = by_rec['own_config/bag'], by_rec['brake/s1/bag']
    assert own['anti_dive_pct_mean'] > paper['anti_dive_pct_mean']


def test_failures_have_their_rows_and_reasons(first_batch):
    with open(first_batch / 'failures.csv', newline='') as stream:
        failures = {row['recording']: row for row in csv.DictReader(stream)}
    assert sorted(failures) == sorted(BAD)
    for rec, reason in BAD.items():
        assert failures[rec]['error'] == 'BagError'
        assert re.search(reason, failures[rec]['reason']), failures[rec]
    assert not [p for p in (first_batch / 'runs').iterdir() if p.name.startswith('.')]


def test_summary_names_its_plots_and_the_worst_event(first_batch):
    text = (first_batch / 'summary.md').read_text()
    pngs = [line.split('(')[1].rstrip(')') for line in text.splitlines()
            if line.startswith('![')]
    assert len(pngs) == 4
    for png in pngs:
        assert (first_batch / png).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert '8 recordings: 4 analysed now, 0 complete from an earlier batch, 4 failed' in text
    assert '| bad/talker | BagError |' in text


def test_second_start_skips_what_is_complete_and_force_redoes_it(first_batch, fleet, capsys):
    before = _markers(first_batch)
    dataset = pq.read_table(first_batch / 'events.parquet')
    assert main(['batch', str(fleet[0]), '--out', str(first_batch), '--workers', '2',
                 '--no-progress']) == 0
    assert '4 already complete' in capsys.readouterr().out
    assert _markers(first_batch) == before
    _assert_same_dataset(first_batch / 'events.parquet', dataset)
    # --force, this time on a running cluster that the batch reaches by its address.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        assert main(['batch', str(fleet[0]), '--out', str(first_batch), '--force',
                     '--scheduler', cluster.scheduler_address, '--workers', '2',
                     '--no-progress']) == 0
    assert '4 analysed, 0 already complete, 4 failed' in capsys.readouterr().out
    after = _markers(first_batch)
    assert sorted(after) == sorted(before)
    assert all(after[name] != before[name] for name in before)
    _assert_same_dataset(first_batch / 'events.parquet', dataset)
