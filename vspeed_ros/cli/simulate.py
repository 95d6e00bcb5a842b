"""
``simulate``: render a synthetic traffic scene with exact ground truth.

    simulate PRESET|scene.yaml -o DIR [--frames N] [--seed S] [--codec FFV1|MJPG]

writes into ``DIR``: ``video.avi``, ``calibration_extrinsics.yaml`` (full
model), ``calibration_points.yaml`` (intrinsics + ground points),
``calibration_homography.yaml`` (ground points only), ``truth.json``,
``truth.csv``, ``scene.yaml`` (the scene as rendered, a template for
your own) and ``roi.yaml`` (a ROS 2 parameter file setting ``blobs.roi`` to
the road region: the carriageway up to vehicle height, projected into the
image).
"""

import argparse
from pathlib import Path
import sys
import time

import cv2
from vspeed_ros.cli.common import run_reporting_errors
from vspeed_ros.core.output.output_files import check_writable
from vspeed_ros.core.pipeline.process_setup import setup_frame_process
from vspeed_ros.core.render.calibration_files import calibration_dict, VARIANTS
from vspeed_ros.core.render.presets import load_preset, preset_dict, PRESETS
from vspeed_ros.core.render.render import render_scene, scene_camera
from vspeed_ros.core.render.road_region import road_polygon, roi_params_text
from vspeed_ros.core.render.scene import load_scene, save_scene, Scene, scene_to_dict
from vspeed_ros.core.render.truth import TruthRecorder
import yaml

CODECS = ('FFV1', 'MJPG')
# Road region of roi.yaml for a 3.5 m lane (scaled with the lane width):
# up to a truck's height, 1 m beyond the shoulders.
ROI_HEIGHT_M = 4.0
ROI_MARGIN_M = 1.0


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser.

    Returns
    -------
    argparse.ArgumentParser
        The parser.

    """
    parser = argparse.ArgumentParser(
        prog='simulate',
        description='Render a synthetic traffic video with exact ground truth: the video, '
                    'its calibration (three variants) and the true position and speed of '
                    'every vehicle in every frame.',
        epilog=f'presets: {", ".join(PRESETS)}')
    parser.add_argument('scene', nargs='?',
                        help='a preset name or a scene YAML file (see --dump-scene)')
    parser.add_argument('-o', '--output', type=Path,
                        help='output directory (created if missing)')
    parser.add_argument('--frames', type=int, default=None,
                        help="number of frames to render (default: the scene's)")
    parser.add_argument('--seed', type=int, default=None,
                        help="seed of textures, noise and shake (default: the scene's)")
    parser.add_argument('--codec', choices=CODECS, default='FFV1',
                        help='video codec: FFV1 lossless (default) or MJPG')
    parser.add_argument('--quality', type=int, default=95,
                        help='MJPG quality 1..100 (default 95)')
    parser.add_argument('--list', action='store_true', help='list the presets and exit')
    parser.add_argument('--dump-scene', action='store_true',
                        help='print the scene as YAML and exit (a template for your own)')
    return parser


def resolve_scene(name: str, frames: int | None, seed: int | None) -> Scene:
    """
    Load a preset or scene file and apply ``--frames`` and ``--seed``.

    Parameters
    ----------
    name : str
        Preset name or path of a scene YAML file.
    frames : int or None
        Frame count override.
    seed : int or None
        Seed override.

    Returns
    -------
    Scene
        The scene.

    Raises
    ------
    ValueError
        If the name is neither a preset nor a readable, valid scene file, or
        an override is invalid.

    """
    if name in PRESETS:
        scene = load_preset(name)
    elif Path(name).is_file():
        scene = load_scene(name)
    else:
        raise ValueError(f'{name}: neither a preset ({", ".join(PRESETS)}) nor a scene file')
    changes = {}
    if frames is not None:
        changes['frames'] = frames
    if seed is not None:
        changes['seed'] = seed
    return scene.with_overrides(**changes) if changes else scene


def open_writer(path: Path, codec: str, fps: float, size: tuple,
                quality: int) -> cv2.VideoWriter:
    """
    Open an AVI writer for the chosen codec.

    Parameters
    ----------
    path : pathlib.Path
        Output file.
    codec : str
        ``'FFV1'`` (FFmpeg, lossless) or ``'MJPG'`` (OpenCV's own writer).
    fps : float
        Frame rate written in the header.
    size : tuple of int
        ``(width, height)``.
    quality : int
        MJPG quality.

    Returns
    -------
    cv2.VideoWriter
        The opened writer.

    Raises
    ------
    ValueError
        If OpenCV cannot open a writer for that codec.

    """
    fourcc = cv2.VideoWriter_fourcc(*codec)
    if codec == 'MJPG':
        writer = cv2.VideoWriter(str(path), cv2.CAP_OPENCV_MJPEG, fourcc, fps, size,
                                 [cv2.VIDEOWRITER_PROP_QUALITY, quality])
    else:
        writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, fourcc, fps, size)
    if not writer.isOpened():
        raise ValueError(f'{path}: OpenCV cannot write {codec} video here')
    return writer


def simulate(scene: Scene, out_dir: Path, codec: str = 'FFV1', quality: int = 95,
             progress: bool = True) -> dict:
    """
    Render a scene into ``out_dir``: video, calibrations, truth.

    Parameters
    ----------
    scene : Scene
        The scene.
    out_dir : pathlib.Path
        Output directory (created).
    codec : str
        ``'FFV1'`` or ``'MJPG'``.
    quality : int
        MJPG quality.
    progress : bool
        Print progress to stderr.

    Returns
    -------
    dict
        Paths written (``video``, ``truth_json``, ``truth_csv``, ``scene``, ``roi``,
        ``calibration_<variant>``) and ``seconds``, the rendering time.

    """
    out_dir.mkdir(parents=True, exist_ok=True)
    camera = scene_camera(scene)
    paths = {'video': out_dir / 'video.avi', 'truth_json': out_dir / 'truth.json',
             'truth_csv': out_dir / 'truth.csv', 'scene': out_dir / 'scene.yaml'}
    for variant in VARIANTS:
        path = out_dir / f'calibration_{variant}.yaml'
        path.write_text(yaml.safe_dump(calibration_dict(scene, camera, variant),
                                       sort_keys=False, default_flow_style=None),
                        encoding='utf-8')
        paths[f'calibration_{variant}'] = path
    save_scene(scene, paths['scene'])
    scale = scene.road.lane_width / 3.5
    paths['roi'] = out_dir / 'roi.yaml'
    paths['roi'].write_text(roi_params_text(road_polygon(
        scene, camera, height_m=ROI_HEIGHT_M * scale, margin_m=ROI_MARGIN_M * scale)),
        encoding='utf-8')
    writer = open_writer(paths['video'], codec, scene.fps, (scene.width, scene.height), quality)
    recorder = TruthRecorder(scene)
    start = time.perf_counter()
    step = max(1, scene.frames // 10)
    try:
        for frame, truth in render_scene(scene):
            writer.write(frame.image)
            recorder.add(truth)
            if progress and (frame.index + 1) % step == 0:
                print(f'simulate: {scene.name}: frame {frame.index + 1}/{scene.frames}',
                      file=sys.stderr)
    finally:
        writer.release()
    seconds = time.perf_counter() - start
    recorder.write_json(paths['truth_json'])
    recorder.write_csv(paths['truth_csv'])
    return dict(paths, seconds=seconds)


def main(argv: list | None = None) -> int:
    """
    Run the command.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success, 2 on bad input.

    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        print('\n'.join(PRESETS))
        return 0
    if args.scene is None:
        parser.error('the scene (a preset name or a scene YAML file) is required')
    if not 1 <= args.quality <= 100:
        parser.error(f'--quality: must be in 1..100, got {args.quality}')
    setup_frame_process()
    return run_reporting_errors('simulate', lambda: render_command(parser, args),
                                (ValueError,), 2)


def render_command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """
    Render (or dump) the scene the options name.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser, for option errors (exit status 2 with usage).
    args : argparse.Namespace
        Parsed options, ``scene`` given.

    Returns
    -------
    int
        0.

    Raises
    ------
    ValueError
        If the scene cannot be resolved, or rendering fails (the message
        then starts with the output directory).

    """
    scene = resolve_scene(args.scene, args.frames, args.seed)
    if args.dump_scene:
        if args.scene in PRESETS and args.frames is None and args.seed is None:
            data = preset_dict(args.scene)
        else:
            data = scene_to_dict(scene)
        print(yaml.safe_dump(data, sort_keys=False, default_flow_style=None), end='')
        return 0
    if args.output is None:
        parser.error('-o/--output DIR is required')
    check_writable(args.output, directory=True, what='-o/--output')
    try:
        result = simulate(scene, args.output, args.codec, args.quality)
    except (ValueError, OSError) as err:
        raise ValueError(f'{args.output}: {err}') from err
    fps = scene.frames / max(result['seconds'], 1e-9)
    print(f'simulate: {scene.name}: {scene.frames} frames {scene.width}x{scene.height} '
          f'in {result["seconds"]:.1f} s ({fps:.0f} frames/s) -> {args.output}',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
