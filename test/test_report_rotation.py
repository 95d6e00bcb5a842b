"""
The rotating report of core/, without ROS: known files after a known run.

A run of 20 frames in which a vehicle finishes on every third frame (frames
2, 5, ..., 17: six vehicles), rotated every 4 vehicles, the JSON rewritten
after each frame that finished one. Known answer: report-0001.json holds
vehicles 1-4 and says 12 frames (it closed at frame 11), report.json holds
5 and 6 and says 20 frames (rewritten once more at the end), no
report-0002.json; the CSV has its header once and the six rows in order.
"""

import csv
import json

import pytest

from vspeed_ros.core.output.report import build_report, CSV_COLUMNS, validate_report
from vspeed_ros.core.output.report_rotation import RotatingReport

FRAMES, EVERY, PER_PART = 20, 3, 4


def _vehicle(number: int, frame: int) -> dict:
    """Return a report entry of a vehicle finished at a frame (no trajectory kept)."""
    return {'id': number, 'first_frame': frame - 2, 'last_frame': frame, 'n_frames': 0,
            'first_stamp': (frame - 2) / 10, 'last_stamp': frame / 10, 'distance_m': 2.0,
            'duration_s': 0.2, 'speed_mps': 10.0 + number, 'speed_kmh': None,
            'heading_deg': 0.0, 'speed_interval_mps': None, 'trajectory': [],
            'speed_path_mps': 10.0 + number, 'speed_fit_mps': None, 'speed_method': 'path',
            'n_measured': 3}


def _run(path, frames_seen: list) -> RotatingReport:
    """Feed the run to a rotating report and return it."""
    reports = RotatingReport(
        path, PER_PART, lambda vehicles: build_report('test', 10.0, frames_seen[0], None,
                                                      vehicles, units='px'))
    number = 0
    for frame in range(FRAMES):
        frames_seen[0] = frame + 1
        if frame % EVERY == EVERY - 1:
            number += 1
            reports.add(_vehicle(number, frame))
            assert len(reports.vehicles) < PER_PART
            if reports.vehicles:
                reports.write()
    reports.write()
    return reports


def test_rotation_files_and_contents(tmp_path):
    path = tmp_path / 'report.json'
    reports = _run(path, [0])
    assert (reports.total, reports.parts_written) == (6, 1)
    first = json.loads((tmp_path / 'report-0001.json').read_text())
    last = json.loads(path.read_text())
    for data in (first, last):
        validate_report(data)
    assert [v['id'] for v in first['vehicles']] == [1, 2, 3, 4]
    assert first['frames'] == 12
    assert [v['id'] for v in last['vehicles']] == [5, 6]
    assert last['frames'] == 20
    assert [v['speed_mps'] for v in last['vehicles']] == [15.0, 16.0]
    assert not (tmp_path / 'report-0002.json').exists()
    text = path.with_suffix('.csv').read_text()
    assert text.count('id,first_frame') == 1
    with open(path.with_suffix('.csv'), newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [int(r['id']) for r in rows] == [1, 2, 3, 4, 5, 6]
    assert [int(r['last_frame']) for r in rows] == [2, 5, 8, 11, 14, 17]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'report-0001.json', 'report.csv', 'report.json']


def test_rotation_every_vehicle_leaves_an_empty_current_part(tmp_path):
    path = tmp_path / 'report.json'
    reports = RotatingReport(path, 1, lambda vehicles: build_report('t', None, 0, None,
                                                                    vehicles))
    for number in (1, 2):
        reports.add(_vehicle(number, 2 * number))
    assert reports.parts_written == 2
    assert [json.loads(reports.part_path(n).read_text())['vehicles'][0]['id']
            for n in (1, 2)] == [1, 2]
    assert json.loads(path.read_text())['vehicles'] == []
    with open(path.with_suffix('.csv'), newline='') as stream:
        assert [int(r['id']) for r in csv.DictReader(stream)] == [1, 2]


def test_without_a_path_counts_and_bounds_the_part(tmp_path):
    reports = _run(None, [0])
    assert (reports.total, reports.parts_written, len(reports.vehicles)) == (6, 1, 2)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('name', ['report.json', 'report.csv', 'report-0003.json'])
def test_existing_files_refused_unless_overwrite(tmp_path, name):
    (tmp_path / name).write_text('earlier\n')
    with pytest.raises(ValueError, match=f'where: .*{name} exists .set allow to replace'):
        RotatingReport(tmp_path / 'report.json', 3, lambda v: {}, what='where',
                       overwrite_hint='allow')
    assert (tmp_path / name).read_text() == 'earlier\n'
    RotatingReport(tmp_path / 'report.json', 3, lambda v: {}, overwrite=True)


def test_write_errors_go_to_on_error(tmp_path):
    path = tmp_path / 'out' / 'report.json'
    path.parent.mkdir()
    messages = []
    reports = RotatingReport(path, 2, lambda vehicles: build_report('t', None, 0, None,
                                                                    vehicles),
                             on_error=messages.append)
    path.parent.rmdir()
    path.parent.write_text('now a file')
    reports.add(_vehicle(1, 2))
    reports.write()
    assert len(messages) == 1 and messages[0].startswith(f'report {path}: cannot write')
