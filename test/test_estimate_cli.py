"""The ``estimate`` command on rendered scenes, bags, and its error paths (issue 5)."""

import csv
import json
import os
from pathlib import Path
import subprocess
import sys

import cv2
import pytest
from vspeed_ros.cli.estimate import main as estimate_main
from vspeed_ros.cli.simulate import main as simulate_main
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.bag_io import BagWriter, image_cdr
import yaml

# One toy car at 18.90 cm/s (Table 1, run 1), 127 frames of 160x120 at 15 fps.
RUN = 'replica_single_1'
TRUE_MPS = 0.189
FPS = 15.0
# The toy is 0.065 m high: its centroid is mapped at half that height. The
# dissertation's scene runs its method (config/vspeed_seed.yaml): the default
# motion evidence reads this slow toy of a 127-frame clip 9 % slow (the
# background model's fast first-seconds learning takes its rear in; a finding,
# docs/accuracy.md "Real footage").
PARAMS = ('/**:\n  ros__parameters:\n    segmentation: {mode: seed}\n'
          '    tracking: {point_height_m: 0.0325, confirm_whole: false, confirm_travel: 0.0}\n')


@pytest.fixture(scope='module')
def scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('estimate_scene')
    assert simulate_main([RUN, '-o', str(out)]) == 0
    (out / 'params.yaml').write_text(PARAMS)
    return out


def write_bag(path: Path, video: Path, duplicates=(), topic='/cam/image_raw', frames=True):
    """Write the video's frames to an mcap bag, stamps index / FPS; repeat some."""
    with BagWriter(path) as bag:
        bag.add_topic(topic, 'sensor_msgs/msg/Image')
        capture = cv2.VideoCapture(str(video))
        index = 0
        while frames:
            ok, image = capture.read()
            if not ok:
                break
            stamp_ns = int(round(index * 1e9 / FPS))
            for _ in range(2 if index in duplicates else 1):
                bag.write(topic, stamp_ns, image_cdr(image, 'bgr8', stamp_ns, 'cam'))
            index += 1
        capture.release()
    return path


def estimate(args, capsys):
    rc = estimate_main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(err: str) -> str:
    lines = [line for line in err.splitlines() if 'error' in line]
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    return lines[0]


def test_video_with_calibration_report_csv_plots_overlay_truth(scene, tmp_path, capsys):
    out = tmp_path / 'out'
    rc, stdout, stderr = estimate(
        [scene / 'video.avi', '--calibration', scene / 'calibration_extrinsics.yaml',
         '--params', scene / 'params.yaml', '--report', out / 'r.json', '--csv', out / 'r.csv',
         '--plots', out / 'plots', '--overlay', out / 'overlay.avi',
         '--truth', scene / 'truth.csv'], capsys)
    assert rc == 0, stderr
    report = json.loads((out / 'r.json').read_text())
    validate_report(report)
    assert report['frames'] == 127 and report['fps'] == FPS
    assert report['calibration']['mode'] == 'extrinsics' and report['units'] == 'm'
    vehicles = [v for v in report['vehicles'] if v['speed_mps'] is not None]
    assert len(vehicles) == 1                                   # one id per vehicle
    (v,) = vehicles
    assert v['speed_mps'] == pytest.approx(TRUE_MPS, rel=0.01)
    assert abs((v['heading_deg'] + 180.0) % 360.0 - 180.0) < 5.0
    rows = list(csv.DictReader((out / 'r.csv').open()))
    assert [int(r['id']) for r in rows] == [x['id'] for x in report['vehicles']]
    assert sorted(p.name for p in (out / 'plots').iterdir()) == sorted(
        ['road_trajectories.png', 'speed_over_time.png']
        + [f'trajectory_3d_id{x["id"]}.png' for x in report['vehicles']])
    overlay = cv2.VideoCapture(str(out / 'overlay.avi'))
    assert int(overlay.get(cv2.CAP_PROP_FRAME_COUNT)) == 127
    overlay.release()
    # The per-vehicle table and the accuracy table on stdout.
    assert 'km/h' in stdout.splitlines()[0]
    assert f'{v["speed_kmh"]:.1f}' in stdout
    assert 'measured' in stdout and 'p95' in stdout and 'matched 1 of 1' in stdout
    assert 'frame 127/127' in stderr                           # progress


def test_without_calibration_image_space(scene, tmp_path, capsys):
    rc, stdout, stderr = estimate([scene / 'video.avi', '--report', tmp_path / 'r.json',
                                   '--params', scene / 'params.yaml', '--quiet'], capsys)
    assert rc == 0
    report = json.loads((tmp_path / 'r.json').read_text())
    assert report['units'] == 'px' and report['calibration'] is None
    (v,) = [v for v in report['vehicles'] if v['speed_mps'] is not None]
    assert v['speed_kmh'] is None
    # The car's ground point moves 17.70 px per 12 frames of 1/15 s: 22.1 px/s.
    assert v['speed_mps'] == pytest.approx(17.695 / 12 * FPS, rel=0.03)
    assert 'px/s' in stdout.splitlines()[0]


def test_bag_input_gives_the_video_speed_and_counts_duplicates(scene, tmp_path, capsys):
    bag = write_bag(tmp_path / 'bag', scene / 'video.avi', duplicates=(10, 50, 90))
    common = ['--calibration', scene / 'calibration_extrinsics.yaml', '--params',
              scene / 'params.yaml', '--quiet']
    rc, _, err = estimate([bag, '--report', tmp_path / 'bag.json'] + common, capsys)
    assert rc == 0, err
    rc, _, _ = estimate([scene / 'video.avi', '--report', tmp_path / 'video.json'] + common,
                        capsys)
    from_bag = json.loads((tmp_path / 'bag.json').read_text())
    from_video = json.loads((tmp_path / 'video.json').read_text())
    assert from_bag['frames'] == 130 and from_bag['stamps']['duplicate'] == 3
    assert from_bag['fps'] == pytest.approx(FPS, rel=0.03)
    speeds = [[v['speed_mps'] for v in r['vehicles']] for r in (from_bag, from_video)]
    assert speeds[0] == pytest.approx(speeds[1], rel=1e-3)


def test_existing_report_is_kept_without_force(scene, tmp_path, capsys):
    report = tmp_path / 'r.json'
    report.write_text('mine')
    rc, _, err = estimate([scene / 'video.avi', '--report', report, '--quiet'], capsys)
    assert rc == 1 and 'r.json' in one_line_error(err) and '--force' in err
    assert report.read_text() == 'mine'
    rc, _, _ = estimate([scene / 'video.avi', '--report', report, '--quiet', '--force'],
                        capsys)
    assert rc == 0 and json.loads(report.read_text())['frames'] == 127


def test_missing_input(tmp_path, capsys):
    rc, _, err = estimate([tmp_path / 'none.avi'], capsys)
    assert rc == 1 and 'none.avi' in one_line_error(err)


def test_unreadable_input(tmp_path, capsys):
    bad = tmp_path / 'bad.avi'
    bad.write_bytes(b'not a video at all' * 10)
    rc, _, err = estimate([bad, '--report', tmp_path / 'r.json'], capsys)
    assert rc == 1 and 'bad.avi' in one_line_error(err)
    assert not (tmp_path / 'r.json').exists()


def test_calibration_of_another_image_size(scene, tmp_path, capsys):
    cal = yaml.safe_load((scene / 'calibration_extrinsics.yaml').read_text())
    cal['image_width'], cal['image_height'] = 320, 240
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump(cal))
    rc, _, err = estimate([scene / 'video.avi', '--calibration', wrong], capsys)
    line = one_line_error(err)
    assert rc == 1 and 'video.avi' in line and '320x240' in line and '160x120' in line


def test_bad_calibration_and_params_files(scene, tmp_path, capsys):
    broken = tmp_path / 'cal.yaml'
    broken.write_text('image_width: 160\n')
    rc, _, err = estimate([scene / 'video.avi', '--calibration', broken], capsys)
    assert rc == 1 and 'cal.yaml' in one_line_error(err)
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    tracking: {min_hits: 0}\n')
    rc, _, err = estimate([scene / 'video.avi', '--params', params], capsys)
    assert rc == 1 and 'tracking.min_hits' in one_line_error(err)


def test_empty_bag_topic(scene, tmp_path, capsys):
    bag = write_bag(tmp_path / 'empty', scene / 'video.avi', frames=False)
    rc, _, err = estimate([bag], capsys)
    line = one_line_error(err)
    assert rc == 1 and 'empty' in line and 'no messages' in line


def test_unknown_bag_topic(scene, tmp_path, capsys):
    bag = write_bag(tmp_path / 'b', scene / 'video.avi', duplicates=())
    rc, _, err = estimate([bag, '--topic', '/nothing'], capsys)
    assert rc == 1 and '/nothing' in one_line_error(err)


def test_console_script_exit_status_and_help(tmp_path):
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, '-m', 'vspeed_ros.cli.estimate',
                           str(tmp_path / 'gone.mp4')], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.strip().count('\n') == 0 and 'gone.mp4' in proc.stderr
    proc = subprocess.run([sys.executable, '-m', 'vspeed_ros.cli.estimate', '--help'],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0
    for option in ('--calibration', '--report', '--csv', '--plots', '--overlay', '--params',
                   '--topic', '--truth', '--force', '--quiet'):
        assert option in proc.stdout


def test_input_breaking_off_keeps_the_report(scene, tmp_path, capsys, monkeypatch):
    import vspeed_ros.cli.estimate as cli
    from vspeed_ros.core.intake.sources import SourceError, VideoFileSource
    real_open = cli.open_input

    def breaking(spec, topic, fps, *options):
        source, info = real_open(spec, topic, fps, *options)

        def frames():
            for frame in source:
                if frame.index == 100:
                    raise SourceError(f'video file {spec}: frame 100 is damaged')
                yield frame
        assert isinstance(source, VideoFileSource)
        return frames(), info

    monkeypatch.setattr(cli, 'open_input', breaking)
    report = tmp_path / 'r.json'
    rc, stdout, err = estimate([scene / 'video.avi', '--calibration',
                                scene / 'calibration_extrinsics.yaml', '--params',
                                scene / 'params.yaml', '--report', report, '--quiet'], capsys)
    assert rc == 1 and 'frame 100 is damaged' in one_line_error(err)
    kept = json.loads(report.read_text())
    validate_report(kept)
    assert kept['frames'] == 100
    (v,) = [v for v in kept['vehicles'] if v['speed_mps'] is not None]
    assert v['speed_mps'] == pytest.approx(TRUE_MPS, rel=0.02)
    assert stdout.splitlines()[0].split()[0] == 'id'


def test_decoder_crash_mid_run_keeps_the_report(scene, tmp_path, capsys, monkeypatch):
    # The decoder child dies by SIGSEGV while the video is read (the frame it
    # decodes is >= 100): estimate lives, writes the report of the frames before
    # and exits 1 with a message naming the file, the signal and the frame.
    import os
    import signal

    import vspeed_ros.cli.estimate as cli
    real_open = cli.open_input

    def crashing(spec, topic, fps, *options):
        source, info = real_open(spec, topic, fps, *options)

        def frames():
            for frame in source:
                yield frame
                if frame.index == 99:
                    os.kill(source.decoder_pid, signal.SIGSEGV)
        return frames(), info

    monkeypatch.setattr(cli, 'open_input', crashing)
    report = tmp_path / 'r.json'
    rc, stdout, err = estimate([scene / 'video.avi', '--calibration',
                                scene / 'calibration_extrinsics.yaml', '--params',
                                scene / 'params.yaml', '--report', report, '--quiet'], capsys)
    line = one_line_error(err)
    assert rc == 1 and 'video.avi' in line and 'killed by signal 11 (SIGSEGV) at frame' in line
    assert int(line.rsplit('at frame ', 1)[1].split()[0]) >= 100
    kept = json.loads(report.read_text())
    validate_report(kept)
    # Frames already handed over before the signal (at most the ring's 4) are kept.
    assert 100 <= kept['frames'] <= 104
    assert stdout.splitlines()[0].split()[0] == 'id'


@pytest.mark.parametrize('option, target', [
    ('--report', 'file/r.json'), ('--csv', 'file/v.csv'), ('--overlay', 'file/o.avi'),
    ('--plots', 'file'), ('--report', '/proc/vspeed/r.json'), ('--report', 'folder')])
def test_unwritable_output_refused_before_any_work(scene, tmp_path, capsys, monkeypatch,
                                                   option, target):
    import vspeed_ros.cli.estimate as cli
    (tmp_path / 'file').write_text('a file, not a folder')
    (tmp_path / 'folder').mkdir()
    opened = []
    monkeypatch.setattr(cli, 'open_input', lambda *a: opened.append(a))
    path = target if target.startswith('/') else tmp_path / target
    rc, _, err = estimate([scene / 'video.avi', option, path, '--quiet'], capsys)
    line = one_line_error(err)
    assert rc == 1 and str(path) in line and option in line
    # Refused before the video was opened.
    assert opened == []


@pytest.mark.parametrize('existing', ['overlay.avi', 'plots/road_trajectories.png'])
def test_existing_overlay_or_plots_refused_before_any_work(scene, tmp_path, capsys, existing):
    out = tmp_path / 'out'
    (out / 'plots').mkdir(parents=True)
    (out / existing).write_bytes(b'keep me')
    rc, _, err = estimate([scene / 'video.avi', '--calibration',
                           scene / 'calibration_extrinsics.yaml', '--report',
                           out / 'report.json', '--plots', out / 'plots', '--overlay',
                           out / 'overlay.avi'], capsys)
    assert rc == 1 and existing.split('/')[-1] in one_line_error(err)
    assert (out / existing).read_bytes() == b'keep me'
    assert not (out / 'report.json').exists()
    assert not [p for p in out.rglob('*') if '.tmp' in p.name]
