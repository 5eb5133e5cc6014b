"""``tractor-pitch batch`` without Dask: finding recordings, configs, atomic files, markers."""

import dataclasses
import hashlib
import os
import shutil
import sys
from pathlib import Path

import pytest

from tractor_pitch_ros.cli import main
from tractor_pitch_ros.config import shipped_config_path
from tractor_pitch_ros.fleet import store
from tractor_pitch_ros.fleet.analyze_adapter import EVENT_COLUMNS, EVENTS_CSV
from tractor_pitch_ros.fleet.inputs import BESIDE_CONFIG, InputsError, find_recordings

FIXTURES = Path(__file__).resolve().parents[2] / 'shared' / 'fixtures' / 'rosbag2'
if not FIXTURES.is_dir():  # a worktree under /work/wt
    FIXTURES = Path('/work/shared/fixtures/rosbag2')


def _bag(folder: Path, storage: str = 'mcap.mcap') -> Path:
    """Make a stand-in bag folder (discovery looks at metadata.yaml and suffixes only)."""
    folder.mkdir(parents=True)
    (folder / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (folder / storage).write_bytes(b'')
    return folder


@pytest.fixture
def tree(tmp_path):
    """day1/a/bag, day1/b/bag (sqlite3), day2/c.mcap, day2/.hidden/d.mcap, day2/notes.txt."""
    _bag(tmp_path / 'fleet' / 'day1' / 'a' / 'bag')
    _bag(tmp_path / 'fleet' / 'day1' / 'b' / 'bag', 'b.db3')
    (tmp_path / 'fleet' / 'day2').mkdir()
    (tmp_path / 'fleet' / 'day2' / 'c.mcap').write_bytes(b'')
    (tmp_path / 'fleet' / 'day2' / '.hidden').mkdir()
    (tmp_path / 'fleet' / 'day2' / '.hidden' / 'd.mcap').write_bytes(b'')
    (tmp_path / 'fleet' / 'day2' / 'notes.txt').write_text('not a recording\n')
    return tmp_path


def test_folder_is_searched_recursively_and_bag_folders_are_one_recording(tree):
    found = find_recordings([tree / 'fleet'])
    assert [r.relative for r in found] == ['day1/a/bag', 'day1/b/bag', 'day2/c.mcap']
    assert [r.name for r in found] == ['day1__a__bag', 'day1__b__bag', 'day2__c.mcap']
    assert all(r.path.is_absolute() for r in found)


def test_list_file_entries_are_relative_to_the_list_and_duplicates_count_once(tree):
    listing = tree / 'fleet' / 'todo.txt'
    listing.write_text('# the fleet\nday1/a/bag\n\nday2/c.mcap  # one file\nday1\n')
    found = find_recordings([listing, tree / 'fleet' / 'day2' / 'c.mcap'])
    assert [r.relative for r in found] == ['day1/a/bag', 'day2/c.mcap', 'b/bag']


def test_same_relative_path_from_two_inputs_gets_distinct_run_names(tree):
    shutil.copytree(tree / 'fleet' / 'day1', tree / 'other')
    found = find_recordings([tree / 'fleet' / 'day1', tree / 'other'])
    assert [r.relative for r in found] == ['a/bag', 'b/bag', 'a/bag', 'b/bag']
    assert [r.name for r in found] == ['a__bag', 'b__bag', 'a__bag-2', 'b__bag-2']


def test_config_beside_the_recording_wins_over_the_option(tree):
    option = tree / 'option.yaml'
    option.write_text('option\n')
    beside = tree / 'fleet' / 'day1' / 'b' / BESIDE_CONFIG
    beside.write_text('beside\n')
    inside = tree / 'fleet' / 'day1' / 'a' / 'bag' / BESIDE_CONFIG
    inside.write_text('inside\n')
    found = {r.relative: r for r in find_recordings([tree / 'fleet'], option)}
    assert found['day1/a/bag'].config == inside
    assert found['day1/b/bag'].config == beside
    assert found['day2/c.mcap'].config == option
    assert found['day1/b/bag'].config_sha256 == hashlib.sha256(b'beside\n').hexdigest()
    shipped = hashlib.sha256(shipped_config_path().read_bytes()).hexdigest()
    assert find_recordings([tree / 'fleet' / 'day2'])[0].config_sha256 == shipped


def test_the_output_folder_is_not_searched(tree):
    out = tree / 'fleet' / 'out'
    _bag(out / 'runs' / 'x')
    assert 'out/runs/x' not in [r.relative for r in find_recordings([tree / 'fleet'],
                                                                    exclude=out)]


@pytest.mark.parametrize('make, match', [
    (lambda root: root / 'missing', 'no such file'),
    (lambda root: root / 'fleet' / 'day2' / 'notes.txt', 'no such file'),
    (lambda root: (root / 'empty').mkdir() or root / 'empty', 'no recording'),
])
def test_bad_inputs_are_one_clear_error(tree, make, match):
    with pytest.raises(InputsError, match=match):
        find_recordings([make(tree)])


def test_cli_bad_input_exits_2_with_one_line(tree, capsys):
    assert main(['batch', str(tree / 'missing'), '--out', str(tree / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'no such file or directory' in err


def test_atomic_write_leaves_the_old_file_when_the_writer_dies(tmp_path):
    target = tmp_path / 'events.parquet'
    target.write_text('complete old file')

    def dies(tmp):
        tmp.write_text('half')
        raise KeyboardInterrupt  # a kill between writing and renaming

    with pytest.raises(KeyboardInterrupt):
        store.atomic_write(target, dies)
    assert target.read_text() == 'complete old file'
    assert os.listdir(tmp_path) == ['events.parquet']


def test_only_a_folder_with_a_matching_marker_is_complete(tree, tmp_path):
    rec = find_recordings([tree / 'fleet' / 'day2'])[0]
    out = tmp_path / 'out'
    assert store.completed_rows(out, rec) is None
    filled = store.partial_run_dir(out, rec)
    filled.mkdir(parents=True)
    (filled / EVENTS_CSV).write_text(','.join(EVENT_COLUMNS) + '\n')
    marker = {'recording': rec.relative, 'config_sha256': rec.config_sha256}
    store.commit_run(out, rec, filled, marker)
    assert store.completed_rows(out, rec) == []
    other_config = dataclasses.replace(rec, config_sha256='0' * 64)
    assert store.completed_rows(out, other_config) is None


def test_leftovers_of_a_killed_batch_are_removed(tmp_path):
    (tmp_path / 'runs' / '.a.partial-0123').mkdir(parents=True)
    (tmp_path / '.events.parquet.partial-4567').write_text('half')
    (tmp_path / 'runs' / 'b').mkdir()
    assert store.remove_partials(tmp_path) == 2
    assert sorted(p.name for p in tmp_path.rglob('*')) == ['b', 'runs']


@pytest.mark.skipif(not FIXTURES.is_dir(), reason='shared rosbag2 fixtures not present')
def test_fixture_bags_are_found():
    found = find_recordings([FIXTURES])
    assert {r.relative for r in found} >= {'mcap_talker', 'sqlite3_talker'}


@pytest.mark.parametrize('module', ['distributed', 'pyarrow'])
def test_without_dask_or_pyarrow_the_batch_says_what_to_install(
        module, tree, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    assert main(['batch', str(tree / 'fleet'), '--out', str(tree / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f'({module} is missing): pip install' in err
