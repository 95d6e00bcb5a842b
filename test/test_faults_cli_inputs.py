"""
Fault injection, corrupt tool inputs: every file input of every tool, five ways broken.

Each file input of ``estimate``, ``calibrate``, ``simulate``, ``bag_play`` and
``video_to_bag`` is given a missing path, a directory, an empty file, random
bytes and a truncated real file. The tool must exit non-zero with a one-line
error on stderr that names the file, and no traceback: its ``main()`` returns
(or argparse exits) instead of raising. The tools run in-process (their
``main(argv)``), and a few run as installed executables to check the same
from outside.
"""

from pathlib import Path
import re
import subprocess

import cv2
import fault_videos
import nodes_synthetic
import numpy as np
from proc_utils import executable
import pytest

from vspeed_ros.cli import calibrate, estimate, simulate, video_to_bag
from vspeed_ros.ros import bag_play
from vspeed_ros.ros.bag_io import BagWriter, image_cdr

BREAKAGES = ('missing', 'directory', 'empty', 'random', 'truncated')


@pytest.fixture(scope='module')
def real_files(tmp_path_factory, repo_root):
    """Write one valid file of each kind; return ``{kind: path}``."""
    folder = tmp_path_factory.mktemp('real')
    images = nodes_synthetic.frames(10)
    video = folder / 'clip.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 25.0, (160, 120))
    for image in images:
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    writer.release()
    frame = folder / 'frame.png'
    cv2.imwrite(str(frame), images[0])
    bag = folder / 'bag'
    with BagWriter(bag) as bag_writer:
        bag_writer.add_topic('/image_raw', 'sensor_msgs/msg/Image')
        for k, image in enumerate(images):
            bag_writer.write('/image_raw', (k + 1) * 40_000_000,
                             image_cdr(image, 'mono8', (k + 1) * 40_000_000, 'camera'))
    points = folder / 'points.csv'
    points.write_text('u,v,x,y\n10,100,0,0\n150,100,10,0\n140,20,10,30\n20,20,0,30\n')
    truth = folder / 'truth.csv'
    truth.write_text('id,speed_mps\n1,10.0\n2,12.5\n')
    scene = folder / 'scene.yaml'
    scene.write_text(subprocess.run(
        [executable('simulate'), 'replica_single', '--dump-scene'], capture_output=True,
        text=True, check=True).stdout)
    return {'video': video, 'frame': frame, 'bag': next(bag.glob('*.mcap')),
            'calibration': repo_root / 'config' / 'example_road.yaml',
            'params': repo_root / 'config' / 'vspeed.yaml',
            'points': points, 'truth': truth, 'scene': scene}


def broken(kind: str, breakage: str, real: Path, folder: Path) -> Path:
    """
    Make a broken version of a real input file.

    Parameters
    ----------
    kind : str
        Name of the input (file names only).
    breakage : str
        One of :data:`BREAKAGES`.
    real : pathlib.Path
        The valid file it breaks.
    folder : pathlib.Path
        Where to put it.

    Returns
    -------
    pathlib.Path
        The broken input (same suffix as the real one).

    """
    path = folder / f'{kind}_{breakage}{real.suffix}'
    if breakage == 'directory':
        path.mkdir()
    elif breakage == 'empty':
        path.write_bytes(b'')
    elif breakage == 'random':
        path.write_bytes(np.random.default_rng(7).bytes(4096))
    elif breakage == 'truncated':
        data = real.read_bytes()
        path.write_bytes(data[:max(1, min(len(data) // 3, 600))])
    return path


# (tool main, argv builder, kind of the broken input, extra real inputs needed).
CASES = {
    'estimate INPUT': (estimate.main, lambda p, r, o: [str(p), '--quiet'], 'video'),
    'estimate --calibration': (estimate.main, lambda p, r, o: [
        str(r['video']), '--calibration', str(p), '--quiet'], 'calibration'),
    'estimate --params': (estimate.main, lambda p, r, o: [
        str(r['video']), '--params', str(p), '--quiet'], 'params'),
    'estimate --truth': (estimate.main, lambda p, r, o: [
        str(r['video']), '--truth', str(p), '--quiet'], 'truth'),
    'estimate bag': (estimate.main, lambda p, r, o: [str(p), '--quiet'], 'bag'),
    'calibrate road --points': (calibrate.main, lambda p, r, o: [
        'road', '--points', str(p), '--size', '160x120', '-o', str(o / 'road.yaml')],
        'points'),
    'calibrate road --intrinsics': (calibrate.main, lambda p, r, o: [
        'road', '--points', str(r['points']), '--intrinsics', str(p), '-o',
        str(o / 'road.yaml')], 'calibration'),
    'calibrate road --image': (calibrate.main, lambda p, r, o: [
        'road', '--points', str(r['points']), '--image', str(p), '-o',
        str(o / 'road.yaml')], 'frame'),
    'calibrate check calibration': (calibrate.main, lambda p, r, o: [
        'check', str(p), '--image', str(r['frame']), '-o', str(o / 'check.png')],
        'calibration'),
    'calibrate check --image': (calibrate.main, lambda p, r, o: [
        'check', str(r['calibration']), '--image', str(p), '-o', str(o / 'check.png')],
        'frame'),
    'calibrate intrinsics --images': (calibrate.main, lambda p, r, o: [
        'intrinsics', '--images', str(p), '--board', '9x6', '-o', str(o / 'cam.yaml')],
        'frame'),
    'simulate scene': (simulate.main, lambda p, r, o: [str(p), '-o', str(o / 'sim')],
                       'scene'),
    'bag_play bag': (bag_play.main, lambda p, r, o: [str(p), '--quiet'], 'bag'),
    'video_to_bag input': (video_to_bag.main, lambda p, r, o: [
        str(p), '-o', str(o / 'out_bag'), '--quiet'], 'video'),
    'video_to_bag --calibration': (video_to_bag.main, lambda p, r, o: [
        str(r['video']), '-c', str(p), '-o', str(o / 'out_bag'), '--quiet'], 'calibration'),
}


@pytest.mark.parametrize('breakage', BREAKAGES)
@pytest.mark.parametrize('case', sorted(CASES))
def test_broken_file_input_gives_one_line_error(case, breakage, real_files, tmp_path, capsys):
    main, argv, kind = CASES[case]
    path = broken(kind, breakage, real_files[kind], tmp_path)
    out = tmp_path / 'out'
    out.mkdir()
    try:
        status = main(argv(path, real_files, out))
    except SystemExit as exit_:
        status = exit_.code
    err = capsys.readouterr().err
    assert status not in (0, None), f'{case} accepted a {breakage} file: {err}'
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines, f'{case}: no error message'
    assert 'Traceback' not in err
    # The error names the broken file (by path or name).
    assert path.name in lines[-1], f'{case}: {lines[-1]!r} does not name {path.name}'


@pytest.mark.parametrize('tool,argv', [
    ('estimate', ['{missing}', '--quiet']),
    ('bag_play', ['{random}']),
    ('video_to_bag', ['{random}', '-o', '{out}']),
])
def test_installed_tools_fail_without_traceback(tool, argv, tmp_path):
    random = tmp_path / 'random.mcap'
    random.write_bytes(np.random.default_rng(3).bytes(2048))
    names = {'missing': str(tmp_path / 'missing.avi'), 'random': str(random),
             'out': str(tmp_path / 'out_bag')}
    result = subprocess.run([executable(tool), *[a.format(**names) for a in argv]],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert 'Traceback' not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and Path(names['missing' if tool == 'estimate' else 'random']).name \
        in lines[0], result.stderr


# Output checks: each tool refuses an output it cannot write before any work.
UNWRITABLE = ('under_a_file', 'proc', 'file_for_a_folder')


def unwritable(where: str, folder: Path, name: str) -> Path:
    """
    Return an output path that cannot be written.

    Parameters
    ----------
    where : str
        One of :data:`UNWRITABLE`: below a regular file, on the read-only
        ``/proc``, or a regular file where a directory is wanted.
    folder : pathlib.Path
        A scratch folder.
    name : str
        Last part of the path.

    Returns
    -------
    pathlib.Path
        The path.

    """
    (folder / 'plain_file').write_text('a file, not a folder')
    if where == 'under_a_file':
        return folder / 'plain_file' / name
    if where == 'proc':
        return Path('/proc/vspeed_no_such') / name
    return folder / 'plain_file'


@pytest.mark.parametrize('where', UNWRITABLE)
@pytest.mark.parametrize('tool', ['simulate', 'video_to_bag', 'bag_record'])
def test_unwritable_output_refused_at_start(tool, where, real_files, tmp_path):
    output = unwritable(where, tmp_path, 'out')
    argv = {'simulate': [str(real_files['scene']), '-o', str(output)],
            'video_to_bag': [str(real_files['video']), '-o', str(output), '--quiet'],
            # Discovery would wait 30 s for the topic: the refusal comes before it.
            'bag_record': ['/never_published:std_msgs/msg/String', '-o', str(output),
                           '--discover-timeout', '30']}[tool]
    result = subprocess.run([executable(tool), *argv], capture_output=True, text=True,
                            timeout=25)
    assert result.returncode not in (0, None) and 'Traceback' not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(output) in lines[0] and '-o/--output' in lines[0], \
        result.stderr
    assert not (tmp_path / 'plain_file').is_dir()


# The corpus of bad video (fault_videos) and the shared fault clip, through every
# executable that reads a video: each ends with a message or a clean result, never
# a signal. 'fault_clip_opencv' reads the shared clip with the OpenCV decoder, whose
# bundled FFmpeg corrupts the heap on it: the decoder child dies, the tool does not.
VIDEO_CASES = (*sorted(fault_videos.CORPUS), 'fault_clip', 'fault_clip_opencv')
VIDEO_TOOLS = ('estimate', 'video_to_bag', 'intake_node', 'calibrate check')


@pytest.fixture(scope='module')
def bad_videos(tmp_path_factory, shared_data):
    """Return ``{case: (path, decoder)}`` for :data:`VIDEO_CASES`."""
    folder = tmp_path_factory.mktemp('bad_videos')
    cases = {name: (build(folder), 'pyav') for name, build in fault_videos.CORPUS.items()}
    clip = shared_data / 'faults' / 'bgslibrary_demo_48x48.avi'
    cases['fault_clip'] = (clip, 'pyav')
    cases['fault_clip_opencv'] = (clip, 'opencv')
    return cases


def _video_tool_argv(tool: str, video: Path, decoder: str, out: Path, repo_root: Path) -> list:
    """Return the command line of a tool reading ``video``."""
    if tool == 'estimate':
        return [executable('estimate'), str(video), '--report', str(out / 'r.json'),
                '--decoder', decoder, '--quiet']
    if tool == 'video_to_bag':
        return [executable('video_to_bag'), str(video), '-o', str(out / 'bag'), '--decoder',
                decoder, '--quiet']
    if tool == 'intake_node':
        # Nothing subscribes here: no waiting for subscribers (60 s each by default).
        return [executable('intake_node'), '--ros-args', '-p', f'source:={video}', '-p',
                'exit_when_done:=true', '-p', 'rate:=100.0', '-p', f'decoder:={decoder}',
                '-p', 'wait_for_subscribers.mode:=never']
    return [executable('calibrate'), 'check', str(repo_root / 'config' / 'example_road.yaml'),
            '--image', str(video), '-o', str(out / 'check.png')]


@pytest.mark.parametrize('tool', VIDEO_TOOLS)
@pytest.mark.parametrize('case', VIDEO_CASES)
def test_bad_video_never_ends_a_tool_with_a_signal(tool, case, bad_videos, tmp_path,
                                                   repo_root):
    video, decoder = bad_videos[case]
    if tool == 'calibrate check' and decoder != 'pyav':
        pytest.skip('calibrate reads videos with the default decoder only')
    result = subprocess.run(_video_tool_argv(tool, video, decoder, tmp_path, repo_root),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode >= 0, f'{tool} killed by signal {-result.returncode}'
    assert 'Traceback' not in result.stderr, result.stderr
    if result.returncode != 0:
        # One clear line naming the file ends stderr.
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert lines and video.name in lines[-1], result.stderr
        # The good clips are read (calibrate check refuses their size: the example
        # calibration is for 640x480).
        assert tool == 'calibrate check' or case not in ('variable_frame_rate', 'fault_clip'), \
            result.stderr
    elif tool == 'estimate':
        from vspeed_ros.core.output.report import validate_report
        import json
        report = json.loads((tmp_path / 'r.json').read_text())
        validate_report(report)
        expected = {'fault_clip': 51, 'variable_frame_rate': len(fault_videos.VFR_TIMES)}
        if case in expected:
            assert report['frames'] == expected[case]
    if tool == 'video_to_bag' and case == 'variable_frame_rate':
        # header.stamp of each image = the presentation time written, to 1 ms.
        from vspeed_ros.ros.bag_io import iter_image_frames
        stamps = [frame.stamp for frame in iter_image_frames(tmp_path / 'bag')]
        np.testing.assert_allclose(stamps, fault_videos.VFR_TIMES, atol=1e-3)
    if case == 'fault_clip_opencv' and tool != 'calibrate check':
        # The decoder child died of the heap corruption; the tool said so, with
        # the frame (where glibc notices the corruption varies from run to run).
        assert re.search(r'opencv decoder killed by signal \d+ \(SIG[A-Z]+\) at frame \d+',
                         result.stderr), result.stderr
