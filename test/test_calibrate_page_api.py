"""`calibrate page`: its HTTP API, in-process, on a rendered road with a known camera."""

import http.client
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading

from calibrate_page_scene import (intrinsics, scene_and_camera, truth_points, write_clip,
                                  write_frame, write_intrinsics)
import cv2
import numpy as np
import pytest
from vspeed_ros.cli.calibrate import build_parser, main, read_points_csv
from vspeed_ros.cli.calibrate_page import (_start, CalibrationPage, FrameSource,
                                           MAX_BODY_BYTES, MAX_POINTS, output_path,
                                           PageOutputs, PageServer)
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.pipeline.params import load_params_yaml
from vspeed_ros.core.render.calibration_files import calibration_dict
import yaml

ROI = [[0.0, 359.0], [639.0, 359.0], [420.0, 120.0], [200.0, 120.0]]


class Client:
    """Requests to a running page server."""

    def __init__(self, server):
        self.port = server.port

    def request(self, method, path, body=None, headers=None):
        connection = http.client.HTTPConnection('127.0.0.1', self.port, timeout=60)
        sent = {'Content-Type': 'application/json'} if body is not None else {}
        sent.update(headers or {})
        data = body if isinstance(body, (bytes, type(None))) else json.dumps(body).encode()
        connection.request(method, path, body=data, headers=sent)
        response = connection.getresponse()
        payload = response.read()
        connection.close()
        kind = response.getheader('Content-Type', '')
        return response.status, (json.loads(payload) if 'json' in kind else payload), \
            dict(response.getheaders())

    def post(self, path, body, headers=None):
        status, data, _ = self.request('POST', path, body, headers)
        return status, data


def _serve(page):
    server = PageServer(page, port=0, quiet=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return server, thread


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """Run in an empty working directory (where Save writes)."""
    work = tmp_path / 'work'
    work.mkdir()
    monkeypatch.chdir(work)
    return work


def _page(workdir, *, with_intrinsics=True, roi=True, start=None, overwrite=False):
    outputs = PageOutputs(workdir / 'road.yaml', workdir / 'points.csv',
                          workdir / 'roi.yaml' if roi else None, overwrite=overwrite)
    source = FrameSource(write_clip(workdir.parent))
    return CalibrationPage(source, outputs, start=start,
                           intrinsics=intrinsics() if with_intrinsics else None)


@pytest.fixture
def server(workdir):
    """Serve a page in pose mode (the scene intrinsics) with an ROI output."""
    srv, thread = _serve(_page(workdir))
    yield srv
    srv.shutdown()
    srv.server_close()
    thread.join(5)


def _body(pixels, world, **extra):
    body = {'points': [{'pixel': list(p), 'world': None if w is None else list(w)}
                       for p, w in zip(pixels, world)]}
    body.update(extra)
    return body


def _files(folder):
    return {p.name: p.read_bytes() for p in Path(folder).iterdir() if p.is_file()}


def test_server_binds_to_loopback_by_default(workdir):
    page = _page(workdir)
    srv = PageServer(page, port=0)
    try:
        assert srv.server_address[0] == '127.0.0.1' and srv.loopback
        assert srv.url == f'http://127.0.0.1:{srv.port}/'
    finally:
        srv.server_close()
    args = build_parser().parse_args(['page', 'clip.avi'])
    assert args.host == '127.0.0.1' and args.port == 8765


def test_solve_recovers_the_scene_camera(server):
    scene, camera = scene_and_camera()
    pixels, world = truth_points()
    status, r = Client(server).post('/api/solve', _body(pixels, world, roi=ROI))
    assert status == 200 and r['ok'] and r['mode'] == 'pose_from_points'
    assert r['rms_px'] < 1e-4 and r['used'] == len(pixels)
    assert r['camera']['height_m'] == pytest.approx(scene.camera.position[2], abs=1e-4)
    assert not any(p['disagrees'] for p in r['points'])
    np.testing.assert_allclose([p['road'] for p in r['points']], world, atol=1e-4)
    np.testing.assert_allclose([p['reprojected'] for p in r['points']], pixels, atol=1e-4)
    assert r['roi_param'] == ('blobs.roi: [0.0, 359.0, 639.0, 359.0, 420.0, 120.0, 200.0, '
                              '120.0]')
    # Grid points, as sent (simplified to 0.2 px), lie on their labelled line.
    line = next(g for g in r['grid'] if g['label'] == 'x=10 m')
    run = np.array(line['runs'][0])
    u, v = camera.road_to_image(10.0, camera.image_to_road(run[:, 0], run[:, 1])[1])
    assert np.max(np.hypot(u - run[:, 0], v - run[:, 1])) < 0.25
    assert r['horizon'] and len(r['grid']) > 20


def test_solve_without_intrinsics_solves_the_focal_length(workdir):
    srv, thread = _serve(_page(workdir, with_intrinsics=False))
    try:
        pixels, world = truth_points()
        status, r = Client(srv).post('/api/solve', _body(pixels, world))
    finally:
        srv.shutdown()
        srv.server_close()
    # As calibrate road: the focal length and pose from the points' homography.
    assert status == 200 and r['ok'] and r['mode'] != 'homography' and r['camera'] is not None
    # The scene has lens distortion the self-calibration does not model:
    # points disagree by pixels, which the page shows.
    assert r['rms_px'] > 0.5


def test_too_few_points_is_an_answer_not_an_error(server):
    pixels, world = truth_points()
    body = _body(pixels[:4], [*world[:3], None])
    status, r = Client(server).post('/api/solve', body)
    assert status == 200 and not r['ok'] and r['used'] == 3
    assert 'at least 4 points' in r['error']


def test_a_point_off_by_8_px_is_marked(server):
    pixels, world = truth_points()
    pixels = pixels.copy()
    pixels[2] += [0.0, 8.0]
    status, r = Client(server).post('/api/solve', _body(pixels, world))
    assert status == 200
    assert [i for i, p in enumerate(r['points']) if p['disagrees']] == [2]
    assert r['points'][2]['left_out_px'] == pytest.approx(8.0, abs=1e-3)


def test_reference_distance_sets_ctod(server):
    pixels, world = truth_points()
    # The ends are points 0 and 5; a length 1.5 times their true distance.
    meters = 1.5 * float(np.hypot(*(world[5] - world[0])))
    body = _body(pixels, world, reference={'pixels': pixels[[0, 5]].tolist(),
                                           'meters': meters})
    status, r = Client(server).post('/api/solve', body)
    assert status == 200 and r['scale'] == pytest.approx(1.5, abs=1e-6)
    assert r['camera']['height_m'] == pytest.approx(1.5 * 6.5, abs=1e-4)


def test_save_writes_what_calibrate_road_reads(server, workdir, capsys):
    scene, camera = scene_and_camera()
    pixels, world = truth_points()
    status, r = Client(server).post('/api/save', _body(pixels, world, roi=ROI))
    assert status == 200 and r['written'] == ['road.yaml', 'points.csv', 'roi.yaml']
    cal = load_calibration(workdir / 'road.yaml')
    assert cal.mode == 'pose_from_points' and cal.width == scene.width
    check_pixels, check_world = truth_points(16)
    x, y = cal.mapping.image_to_road(check_pixels[:, 0], check_pixels[:, 1])
    assert np.max(np.hypot(x - check_world[:, 0], y - check_world[:, 1])) < 1e-6
    csv_pixels, csv_world = read_points_csv(str(workdir / 'points.csv'))
    np.testing.assert_array_equal(csv_pixels, pixels)
    np.testing.assert_array_equal(csv_world, world)
    assert load_params_yaml(workdir / 'roi.yaml')['blobs.roi'] == \
        tuple(c for p in ROI for c in p)
    # `calibrate road` on the saved points gives the same file.
    write_intrinsics(workdir.parent)
    assert main(['road', '--points', 'points.csv', '--intrinsics',
                 str(workdir.parent / 'camera.yaml'), '-o', 'again.yaml']) == 0
    assert (workdir / 'again.yaml').read_text() == (workdir / 'road.yaml').read_text()
    capsys.readouterr()


def _deep(levels):
    return ('{"points": ' + '[' * levels + ']' * levels + '}').encode()


BAD = [
    ('not json', b'{"points": [', {}, 'not JSON'),
    ('nan', b'{"points": [{"pixel": [NaN, 1], "world": [0, 0]}]}', {}, 'NaN is not a number'),
    ('infinity', b'{"spacing": Infinity}', {}, 'Infinity is not a number'),
    ('not utf-8', b'{"points": "\xff"}', {}, 'not UTF-8'),
    ('a list', b'[]', {}, 'expected a JSON object'),
    ('unknown key', {'points': [], 'path': '/etc/passwd'}, {}, "unknown field 'path'"),
    ('string number', {'points': [{'pixel': ['1', 2], 'world': None}]}, {},
     'points[0].pixel[0]: expected a number'),
    ('boolean', {'points': [{'pixel': [True, 2], 'world': None}]}, {},
     'points[0].pixel[0]: expected a number'),
    ('outside the image', {'points': [{'pixel': [700, 2], 'world': None}]}, {},
     'points[0].pixel[0]: 700 is outside [-0.5, 639.5]'),
    ('huge road', {'points': [{'pixel': [7, 2], 'world': [1e300, 0]}]}, {},
     'points[0].world[0]: 1e+300 is outside'),
    ('three values', {'points': [{'pixel': [7, 2, 3], 'world': None}]}, {},
     'points[0].pixel: expected [a, b]'),
    ('extra point key', {'points': [{'pixel': [7, 2], 'world': None, 'z': 1}]}, {},
     'points[0]: expected'),
    ('too many', {'points': [{'pixel': [7, 2], 'world': None}] * (MAX_POINTS + 1)}, {},
     f'points: {MAX_POINTS + 1} items, at most {MAX_POINTS}'),
    ('roi of two', {'roi': [[1, 1], [5, 5]]}, {}, 'at least 3 vertices'),
    ('reference one end', {'reference': {'pixels': [[1, 1]], 'meters': 3}}, {},
     'reference.pixels: expected 2 points'),
    ('reference same ends', {'reference': {'pixels': [[1, 1], [1, 1]], 'meters': 3}}, {},
     'the two ends are the same pixel'),
    ('reference zero', {'reference': {'pixels': [[1, 1], [9, 9]], 'meters': 0}}, {},
     'reference.meters: must be positive'),
    ('spacing zero', {'spacing': 0}, {}, 'spacing: 0 is outside'),
    ('deep nesting', _deep(100000), {}, 'nested too deeply'),
    ('form post', b'points=1', {'Content-Type': 'application/x-www-form-urlencoded'},
     'Content-Type: expected application/json'),
    ('other origin', {'points': []}, {'Origin': 'http://evil.example'},
     "Origin 'http://evil.example' is not this page"),
    ('rebinding', {'points': []}, {'Host': 'evil.example:8765'}, 'Host header'),
    ('too big', b'{}', {'Content-Length': str(MAX_BODY_BYTES + 1)},
     f'at most {MAX_BODY_BYTES}'),
]


@pytest.mark.parametrize('path', ['/api/solve', '/api/save'])
@pytest.mark.parametrize('name, body, headers, reason', BAD, ids=[b[0] for b in BAD])
def test_bad_request_is_400_with_the_reason_and_writes_nothing(server, workdir, path, name,
                                                               body, headers, reason):
    before = _files(workdir)
    status, r = Client(server).post(path, body, headers)
    assert status == 400
    assert reason in r['error']
    assert _files(workdir) == before


@pytest.mark.parametrize('name, points, reason', [
    ('untyped point', lambda p, w: _body(p, [*w[:-1], None]), 'have no road x, y'),
    ('three points', lambda p, w: _body(p[:3], w[:3]), 'nothing saved: ground_points: at '
                                                       'least 4'),
    ('collinear', lambda p, w: _body([[10, 300], [20, 300], [30, 300], [40, 300]],
                                     [[0, 0], [1, 0], [2, 0], [3, 0]]), 'collinear'),
])
def test_save_of_an_unsolvable_calibration_writes_nothing(server, workdir, name, points,
                                                          reason):
    pixels, world = truth_points()
    status, r = Client(server).post('/api/save', points(pixels, world))
    assert status == 400 and reason in r['error']
    assert _files(workdir) == {}


def test_save_does_not_replace_a_file_it_did_not_start_from(workdir):
    (workdir / 'road.yaml').write_text('someone else\n')
    pixels, world = truth_points()
    srv, thread = _serve(_page(workdir))
    try:
        status, r = Client(srv).post('/api/save', _body(pixels, world))
    finally:
        srv.shutdown()
        srv.server_close()
    assert status == 400 and 'road.yaml: exists' in r['error'] and '--force' in r['error']
    assert _files(workdir) == {'road.yaml': b'someone else\n'}


def test_a_default_output_outside_the_working_directory_is_refused(workdir, tmp_path):
    outside = tmp_path / 'outside'
    outside.mkdir()
    (workdir / 'road.yaml').symlink_to(outside / 'road.yaml')
    with pytest.raises(ValueError, match='outside the working directory'):
        output_path('road.yaml', False, '--output')
    with pytest.raises(ValueError, match='outside the working directory'):
        output_path(str(outside / 'x.yaml'), False, '--output')
    # Named on the command line, it may be anywhere.
    assert output_path(str(outside / 'x.yaml'), True, '--output') == outside / 'x.yaml'


def test_the_command_refuses_a_default_path_outside_before_serving(workdir, tmp_path,
                                                                   capsys):
    outside = tmp_path / 'outside'
    outside.mkdir()
    (workdir / 'points.csv').symlink_to(outside / 'points.csv')
    frame = write_frame(workdir.parent)
    assert main(['page', str(frame), '--port', '0']) == 1
    err = capsys.readouterr().err
    assert err.startswith('calibrate: error: --points: points.csv resolves to')
    assert 'outside the working directory' in err and 'Traceback' not in err


def test_save_refuses_an_output_turned_into_a_link_outside(server, workdir, tmp_path):
    outside = tmp_path / 'outside'
    outside.mkdir()
    (workdir / 'points.csv').symlink_to(outside / 'points.csv')
    pixels, world = truth_points()
    status, r = Client(server).post('/api/save', _body(pixels, world))
    assert status == 400 and 'outside the working directory' in r['error']
    assert not (workdir / 'road.yaml').exists() and list(outside.iterdir()) == []


def test_frames_state_and_page(server):
    client = Client(server)
    status, state, _ = client.request('GET', '/api/state')
    assert status == 200 and (state['width'], state['height'], state['frames']) == \
        (640, 360, 2)
    assert state['mode'] == 'pose_from_points'
    assert state['outputs'] == {'calibration': 'road.yaml', 'points': 'points.csv',
                                'roi': 'roi.yaml'}
    capture = cv2.VideoCapture(str(server.page.source.path))
    expected = [capture.read()[1] for _ in range(2)]
    capture.release()
    for index in (1, 0, 1):
        status, png, headers = client.request('GET', f'/api/frame?index={index}')
        assert status == 200 and headers['Content-Type'] == 'image/png'
        image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        np.testing.assert_array_equal(image, expected[index])
    for query, reason in [('index=2', 'frame 2 is outside 0..1'), ('index=-1', 'index'),
                          ('index=a', 'index'), ('index=1&index=0', 'one frame number')]:
        status, r, _ = client.request('GET', f'/api/frame?{query}')
        assert status == 400 and reason in r['error']
    status, html, headers = client.request('GET', '/')
    assert status == 200 and headers['Content-Type'].startswith('text/html')
    assert "default-src 'none'" in headers['Content-Security-Policy']
    text = html.decode()
    # No external asset: no URL with a scheme or host, no linked file.
    assert not re.search(r'(https?:)?//[a-z0-9.-]+\.[a-z]{2,}', text, re.I)
    assert '<link' not in text and not re.search(r'<script[^>]+src=', text)
    assert client.request('GET', '/../../etc/passwd')[0] == 404


def test_start_from_a_calibration_file_and_points(workdir):
    pixels, world = truth_points()
    body = _body(pixels, world)
    srv, thread = _serve(_page(workdir, start={'points': body['points']}))
    try:
        client = Client(srv)
        assert client.request('GET', '/api/state')[1]['points'] == body['points']
    finally:
        srv.shutdown()
        srv.server_close()


def test_command_serves_on_loopback_and_stops_on_ctrl_c(workdir):
    frame = write_frame(workdir.parent)
    camera = write_intrinsics(workdir.parent)
    process = subprocess.Popen([sys.executable, '-m', 'vspeed_ros.cli.calibrate', 'page',
                                str(frame), '--intrinsics', str(camera), '--port', '0'],
                               stderr=subprocess.PIPE, text=True, cwd=workdir,
                               env=dict(os.environ, PYTHONUNBUFFERED='1'))
    try:
        lines = []
        for line in process.stderr:
            lines.append(line)
            if 'open http' in line:
                break
        match = re.search(r'open http://127\.0\.0\.1:(\d+)/', lines[-1])
        assert match, lines
        assert 'pose from points' in ''.join(lines) and 'warning' not in ''.join(lines)
        connection = http.client.HTTPConnection('127.0.0.1', int(match.group(1)), timeout=30)
        connection.request('GET', '/api/state')
        state = json.loads(connection.getresponse().read())
        assert state['source'] == 'frame.png' and state['frames'] == 1
    finally:
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    assert process.returncode == 0 and 'stopped' in err and 'Traceback' not in err


def test_help_lists_page(capsys):
    with pytest.raises(SystemExit):
        main(['--help'])
    assert 'page' in capsys.readouterr().out


def test_frames_of_a_real_clip_are_the_decoded_frames(shared_data):
    path = shared_data / 'traffic' / 'highway_cctv_320x240.avi'
    capture = cv2.VideoCapture(str(path))
    decoded = []
    while True:
        ok, image = capture.read()
        if not ok:
            break
        decoded.append(image)
    capture.release()
    source = FrameSource(path)
    try:
        assert (source.width, source.height) == (320, 240) and source.fps == 25.0
        for index in (len(decoded) // 2, 5, len(decoded) - 1, 6, 0, 7):
            np.testing.assert_array_equal(source.read(index), decoded[index])
        # The header counts more frames than the file holds: refused by name.
        if source.count > len(decoded):
            with pytest.raises(ValueError, match='may be shorter than its header'):
                source.read(source.count - 1)
    finally:
        source.close()


def test_start_from_a_calibration_with_extrinsics_or_points(workdir):
    scene, camera = scene_and_camera()
    clip = write_clip(workdir.parent)
    source = FrameSource(clip)
    for variant in ('extrinsics', 'points'):
        path = workdir.parent / f'{variant}.yaml'
        path.write_text(yaml.safe_dump(calibration_dict(scene, camera, variant)))
        args = build_parser().parse_args(['page', str(clip), '--calibration', str(path)])
        found, start, shown = _start(args, source)
        assert found is not None and found.width == scene.width
        page = CalibrationPage(source, PageOutputs(workdir / 'road.yaml',
                                                   workdir / 'points.csv'),
                               intrinsics=found, start=start, shown=shown)
        r = page.solve({'points': start.get('points', [])})
        assert r['ok'] and r['camera']['height_m'] == pytest.approx(6.5, abs=1e-6)
        if variant == 'extrinsics':
            # Drawn from the file until 4 points have road coordinates.
            assert shown is not None and r['source'] == 'file' and 'note' in r
        else:
            assert len(start['points']) == 12 and r['source'] == 'points'


def test_a_calibration_for_another_image_size_is_refused(workdir, capsys):
    frame = workdir.parent / 'small.png'
    cv2.imwrite(str(frame), np.zeros((240, 320, 3), np.uint8))
    camera = write_intrinsics(workdir.parent)
    assert main(['page', str(frame), '--intrinsics', str(camera), '--port', '0']) == 1
    err = capsys.readouterr().err
    assert 'the intrinsics are for 640x360 images, small.png is 320x240' in err


def test_host_beyond_loopback_warns(workdir, capsys):
    frame = write_frame(workdir.parent)
    # 192.0.2.1 (TEST-NET-1) is not on this machine: the warning, then the
    # refusal to listen, and nothing is ever exposed.
    assert main(['page', str(frame), '--host', '192.0.2.1', '--port', '0']) == 1
    err = capsys.readouterr().err
    assert 'warning: serving on 192.0.2.1, not only this machine' in err
    assert 'error: --host/--port: cannot listen on 192.0.2.1:0' in err


def test_an_output_turned_into_a_directory_is_refused_before_writing(server, workdir):
    (workdir / 'points.csv').mkdir()
    pixels, world = truth_points()
    status, r = Client(server).post('/api/save', _body(pixels, world))
    assert status == 400
    assert 'nothing saved: output: ' in r['error'] and 'is a directory' in r['error']
    assert not (workdir / 'road.yaml').exists()


def test_a_disk_error_names_what_was_written_before_it(server, workdir, monkeypatch):
    import vspeed_ros.cli.calibrate_page as calibrate_page

    def disk_full(*_):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(calibrate_page, 'points_csv_text', disk_full)
    pixels, world = truth_points()
    status, r = Client(server).post('/api/save', _body(pixels, world))
    assert status == 400
    assert r['error'] == ('points.csv: cannot write (No space left on device); written '
                          'before it: road.yaml')
    assert load_calibration(workdir / 'road.yaml').mode == 'pose_from_points'
    assert sorted(p.name for p in workdir.iterdir()) == ['road.yaml']  # no temporary left
