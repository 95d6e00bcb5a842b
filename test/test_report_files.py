"""Report JSON (DESIGN.md schema), CSV, accuracy table, plots and overlay."""

import csv
import json

import numpy as np
import pytest
from tracking_scenes import blob_frames, Car, road_camera

from vspeed_ros.core.formats.tables import empty_vehicles, VEHICLE_DTYPE
from vspeed_ros.core.output.overlay import draw_overlay
from vspeed_ros.core.output.plots import road_segments, write_plots
from vspeed_ros.core.output.report import accuracy_table, build_report, CSV_COLUMNS, \
    format_accuracy_table, format_vehicle_table, read_truth, read_truth_csv, validate_report, \
    write_report_json, write_vehicles_csv
from vspeed_ros.core.pipeline.frame_pipeline import TrackingStep

CARS = [Car(-2.0, 3.0, 90.0, 15.0), Car(2.0, 45.0, 270.0, 12.0)]


@pytest.fixture(scope='module')
def report():
    step = TrackingStep({'tracking.measure_point': 'bottom_centre'}, road_camera())
    for i, (t, blobs) in enumerate(blob_frames(CARS, 30.0, 60)):
        step.process(blobs, t, i)
    entries = [step.vehicle_entry(h) for h in step.finish()]
    return build_report('scene.avi', 30.0, 60, {'mode': 'extrinsics',
                                                'reprojection_error_px': 0.25}, entries,
                        stamps={'accepted': 60})


def test_report_has_the_design_schema(report):
    validate_report(report)
    assert list(report)[:5] == ['source', 'fps', 'frames', 'calibration', 'vehicles']
    assert report['calibration'] == {'mode': 'extrinsics', 'reprojection_error_px': 0.25}
    v = report['vehicles'][0]
    for key in ('id', 'first_frame', 'last_frame', 'n_frames', 'first_stamp', 'last_stamp',
                'distance_m', 'duration_s', 'speed_mps', 'speed_kmh', 'heading_deg',
                'trajectory', 'speed_path_mps', 'speed_fit_mps'):
        assert key in v
    assert [v['id'] for v in report['vehicles']] == [1, 2]
    assert v['speed_kmh'] == pytest.approx(v['speed_mps'] * 3.6, abs=1e-3)
    assert v['speed_mps'] == pytest.approx(15.0, rel=0.01)
    assert v['heading_deg'] == pytest.approx(90.0, abs=1.0)
    assert report['vehicles'][1]['heading_deg'] == pytest.approx(270.0, abs=1.0)
    point = v['trajectory'][0]
    assert set(point) >= {'frame', 't', 'u', 'v', 'x', 'y', 'speed_mps'}
    assert (v['first_frame'], v['last_frame'], v['n_frames']) == (0, 59, 60)


def test_schema_violations_are_named(report):
    broken = json.loads(json.dumps(report))
    del broken['vehicles'][1]['speed_mps']
    with pytest.raises(ValueError, match=r"vehicles\[1\] has no 'speed_mps'"):
        validate_report(broken)
    broken = json.loads(json.dumps(report))
    broken['frames'] = '60'
    with pytest.raises(ValueError, match='frames'):
        validate_report(broken)


def test_json_and_csv_files(tmp_path, report):
    path = write_report_json(tmp_path / 'out' / 'report.json', report)
    assert json.loads(path.read_text()) == report
    write_report_json(path, report)            # ours: may be replaced
    rows = list(csv.DictReader(write_vehicles_csv(tmp_path / 'v.csv', report).open()))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [int(r['id']) for r in rows] == [1, 2]
    assert float(rows[1]['speed_mps']) == report['vehicles'][1]['speed_mps']
    assert not list(tmp_path.glob('**/*.tmp'))


def test_refuses_to_overwrite_a_file_it_did_not_write(tmp_path, report):
    path = tmp_path / 'keep.json'
    path.write_text('precious')
    with pytest.raises(FileExistsError, match='keep.json'):
        write_report_json(path, report)
    assert path.read_text() == 'precious'
    write_report_json(path, report, overwrite=True)
    validate_report(json.loads(path.read_text()))


def test_vehicle_table_text(report):
    lines = format_vehicle_table(report).splitlines()
    assert len(lines) == 3 and 'km/h' in lines[0]
    assert lines[1].split()[0] == '1'
    assert f'{report["vehicles"][0]["speed_kmh"]:.1f}' in lines[1]


def test_accuracy_table_by_frame_window(tmp_path, report):
    truth = tmp_path / 'truth.csv'
    # simulate's truth.csv layout; ids are not the tracker's.
    truth.write_text('id,speed_mps,speed_kmh,heading_deg,first_frame,last_frame\n'
                     '7,12.5,45.0,270.0,0,59\n'
                     '8,15.0,54.0,90.0,0,59\n'
                     '9,30.0,108.0,0.0,100,150\n')
    table = accuracy_table(report['vehicles'], read_truth_csv(truth))
    rows = table['rows']
    assert [r['id'] for r in rows] == [2, 1, None]       # matched by window + heading
    computed = report['vehicles'][1]['speed_mps'] * 3.6
    assert rows[0]['computed_kmh'] == pytest.approx(computed, abs=1e-3)
    assert rows[0]['abs_error_kmh'] == pytest.approx(abs(computed - 45.0), abs=1e-3)
    assert rows[0]['pct_error'] == pytest.approx(abs(computed - 45.0) / 45.0 * 100, abs=1e-3)
    errors = [rows[0]['pct_error'], rows[1]['pct_error']]
    s = table['summary']
    assert s['matched'] == 2 and s['missed'] == 1
    assert s['mean_pct_error'] == pytest.approx(np.mean(errors), abs=1e-3)
    assert s['median_pct_error'] == pytest.approx(np.median(errors), abs=1e-3)
    assert s['p95_pct_error'] == pytest.approx(np.percentile(errors, 95), abs=1e-3)
    text = format_accuracy_table(table)
    assert 'median' in text and 'p95' in text and 'matched 2 of 3' in text


def test_accuracy_table_by_id_and_by_time(tmp_path, report):
    by_id = tmp_path / 'id.csv'
    by_id.write_text('id,speed_kmh\n2,43.2\n')
    (row,) = accuracy_table(report['vehicles'], read_truth_csv(by_id))['rows']
    assert row['id'] == 2 and row['measured_kmh'] == pytest.approx(43.2)
    by_time = tmp_path / 'time.csv'
    by_time.write_text('t_start,t_end,heading_deg,speed_mps\n0.0,2.0,90,15\n')
    (row,) = accuracy_table(report['vehicles'], read_truth_csv(by_time))['rows']
    assert row['id'] == 1


@pytest.mark.parametrize('text, message', [
    ('id,heading_deg\n1,0\n', 'no speed column'),
    ('speed_mps,lane\n3,1\n', 'needs an id column'),
    ('id,speed_mps\n1,fast\n', 'line 2'),
])
def test_bad_truth_files(tmp_path, text, message):
    path = tmp_path / 't.csv'
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_truth_csv(path)


def test_plots_are_written(tmp_path, report):
    paths = write_plots(report, tmp_path / 'plots')
    names = sorted(p.name for p in paths)
    assert names == ['road_trajectories.png', 'speed_over_time.png',
                     'trajectory_3d_id1.png', 'trajectory_3d_id2.png']
    for p in paths:
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and p.stat().st_size > 5000


def test_a_stitched_track_is_drawn_without_its_gap(tmp_path):
    # One car unseen for frames 20-44 (0.83 s, longer than max_coast_s), continued by stitching.
    step = TrackingStep({'tracking.measure_point': 'bottom_centre', 'tracking.stitch_s': 2.0},
                        road_camera())
    for i, (t, blobs) in enumerate(blob_frames(CARS[:1], 30.0, 60)):
        step.process(blobs if not 20 <= i < 45 else blobs[:0], t, i)
    (entry,) = [step.vehicle_entry(h) for h in step.finish()]
    frames = np.array([p['frame'] for p in entry['trajectory']])
    assert frames.min() == 0 and frames.max() == 59 and np.diff(frames).max() > 1
    segments, speeds = road_segments(entry)
    # One segment per pair of consecutive frames, none across the gap.
    assert len(segments) == len(speeds) == int(np.sum(np.diff(frames) == 1))
    first = {p['frame']: (p['x'], p['y']) for p in entry['trajectory']}
    ends = {tuple(np.round(seg[1], 6)) for seg in segments}
    after_gap = frames[1:][np.diff(frames) > 1][0]
    assert tuple(np.round(first[after_gap], 6)) not in ends
    report = build_report('scene.avi', 30.0, 60, None, [entry])
    assert len(write_plots(report, tmp_path)) == 3


def test_plots_never_replace_foreign_files_and_leave_no_temporary(tmp_path, report):
    folder = tmp_path / 'plots'
    folder.mkdir()
    foreign = folder / 'road_trajectories.png'
    foreign.write_bytes(b'not ours')
    with pytest.raises(FileExistsError, match='road_trajectories.png'):
        write_plots(report, folder)
    assert foreign.read_bytes() == b'not ours'
    assert sorted(p.name for p in folder.iterdir()) == ['road_trajectories.png']
    paths = write_plots(report, folder, overwrite=True)
    assert foreign.read_bytes()[:4] == b'\x89PNG' and len(paths) == 4
    # What this process wrote it may rewrite (speed_node rewrites on each vehicle).
    assert write_plots(report, folder) == paths
    assert not [p for p in folder.iterdir() if '.tmp' in p.name]


def test_overlay_draws_boxes_ids_and_trails():
    image = np.full((120, 160), 100, np.uint8)
    vehicles = np.zeros(1, VEHICLE_DTYPE)
    vehicles['id'], vehicles['u'], vehicles['v'], vehicles['speed'] = 4, 80, 60, 10.0
    out = draw_overlay(image, vehicles, boxes={4: (60, 40, 40, 30)},
                       trails={4: [(20, 100), (50, 80), (80, 60)]})
    assert out.shape == (120, 160, 3) and image.max() == 100      # input untouched
    assert np.any(out[40, 60:100] != 100)                         # box top edge
    assert np.any(out[60, 78:83] != 100)                          # centre dot
    assert np.all(draw_overlay(image, empty_vehicles())[..., 0] == 100)
    with pytest.raises(ValueError, match='uint8'):
        draw_overlay(image.astype(np.float32), vehicles)


def test_accuracy_table_from_per_frame_truth(tmp_path, report):
    # simulate's truth.json: same frame windows and headings unknown, so
    # only the positions tell the vehicles apart; listed in reverse order.
    vehicles = []
    for vid, car in ((5, CARS[1]), (4, CARS[0])):
        frames = [{'frame': i, 'x': car.position(i / 30.0)[0], 'y': car.position(i / 30.0)[1],
                   'speed_mps': car.speed + 0.01 * i} for i in range(60)]
        vehicles.append({'id': vid, 'speed_mps': car.speed, 'frames': frames})
    path = tmp_path / 'truth.json'
    path.write_text(json.dumps({'vehicles': vehicles}))
    rows = accuracy_table(report['vehicles'], read_truth(path))['rows']
    assert [(r['truth_id'], r['id']) for r in rows] == [(5, 2), (4, 1)]
    # The true speed is averaged over the frames the vehicle was measured in.
    assert rows[1]['measured_kmh'] == pytest.approx((15.0 + 0.01 * 29.5) * 3.6, abs=1e-3)
    with pytest.raises(ValueError, match='not a truth file'):
        path.write_text('{"vehicles": [{"id": 1}]}')
        read_truth(path)


def test_vehicle_table_hides_tracks_without_speed(report):
    short = json.loads(json.dumps(report))
    short['vehicles'][1].update(speed_mps=None, speed_kmh=None, heading_deg=None)
    lines = format_vehicle_table(short).splitlines()
    assert len(lines) == 3 and lines[-1].startswith('(1 more track')
    full = format_vehicle_table(short, hide_unmeasured=False).splitlines()
    assert len(full) == 3 and full[-1].split()[:2] == ['2', '-\u00b0']
