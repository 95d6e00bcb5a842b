"""
What the ``demo`` replays: the user's footage checked, or the scene rendered, made a bag.

:func:`prepare_input` checks ``--video`` (with its calibration and truth) or
renders the ``--scene`` with ``simulate``; :func:`make_bag` turns the video
into a rosbag2 with ``video_to_bag``. A problem is a :class:`DemoError`,
one line naming it.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path
import shutil


from vspeed_ros.cli import video_to_bag
from vspeed_ros.cli.demo_lines import progress
from vspeed_ros.cli.simulate import resolve_scene, simulate
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.intake.sources import SourceError
from vspeed_ros.ros.bag_io import BagError, BagReader


class DemoError(Exception):
    """A problem with an input or a process; the message is one line naming it."""


# Exit statuses (an interrupted run: cli.common.EXIT_INTERRUPTED).
EXIT_OK, EXIT_ERROR = 0, 1


@dataclass
class DemoInput:
    """
    What the demo replays.

    Attributes
    ----------
    video : pathlib.Path
        The video (rendered or the user's).
    calibration : pathlib.Path or None
        Road calibration; None: image-space speeds (px/s).
    truth : pathlib.Path or None
        True speeds (``truth.csv`` of ``simulate``); None: no accuracy table.
    synthetic : bool
        Whether the video was rendered here.

    """

    video: Path
    calibration: Path | None
    truth: Path | None
    synthetic: bool


def prepare_input(args: argparse.Namespace, out: Path) -> DemoInput:
    """
    Check the user's footage, or render the scene into ``out/scene``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.
    out : pathlib.Path
        Output folder.

    Returns
    -------
    DemoInput
        Video, calibration and truth.

    Raises
    ------
    DemoError
        A missing video, calibration or truth file, an invalid calibration,
        or a scene that cannot be rendered.

    """
    if args.video is not None:
        if not args.video.exists():
            raise DemoError(f'video {args.video}: no such file or folder')
        for label, path in (('calibration', args.calibration), ('truth', args.truth)):
            if path is not None and not path.is_file():
                raise DemoError(f'{label} {path}: no such file')
        if args.calibration is not None:
            try:
                load_calibration(args.calibration)
            except ValueError as err:
                raise DemoError(f'calibration {args.calibration}: {err}') from err
        return DemoInput(args.video, args.calibration, args.truth, synthetic=False)
    if args.calibration is not None or args.truth is not None:
        raise DemoError('--calibration and --truth describe --video; give --video too')
    try:
        scene = resolve_scene(args.scene, args.frames, None)
    except ValueError as err:
        raise DemoError(f'scene {args.scene}: {err}') from err
    progress(f'rendering scene {scene.name!r}: {scene.frames} frames {scene.width}x'
             f'{scene.height} at {scene.fps:g} fps, {len(scene.vehicles)} vehicles '
             f'-> {out / "scene"}')
    try:
        paths = simulate(scene, out / 'scene', progress=False)
    except (ValueError, OSError) as err:
        raise DemoError(f'scene {args.scene}: cannot render into {out / "scene"}: {err}') \
            from err
    return DemoInput(paths['video'], paths['calibration_extrinsics'], paths['truth_csv'],
                     synthetic=True)


def make_bag(inputs: DemoInput, bag: Path, storage: str) -> tuple[int, float]:
    """
    Turn the video into a bag with ``video_to_bag`` (in process).

    Parameters
    ----------
    inputs : DemoInput
        The video and its calibration.
    bag : pathlib.Path
        Bag directory; an earlier demo bag there is replaced.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.

    Returns
    -------
    frames : int
        Images in the bag.
    duration : float
        Seconds from its first to its last image stamp.

    Raises
    ------
    DemoError
        When the video cannot be read or the bag written.

    """
    if bag.exists():
        if not (bag / 'metadata.yaml').is_file():
            raise DemoError(f'{bag}: exists and is not a bag; move it away')
        shutil.rmtree(bag)
    argv = [str(inputs.video), '-o', str(bag), '-s', storage, '--quiet']
    if inputs.calibration is not None:
        argv += ['-c', str(inputs.calibration)]
    try:
        video_to_bag.convert(video_to_bag.build_parser().parse_args(argv))
        with BagReader(bag) as reader:
            stamps = [t for _, _, t, _ in reader.messages(['/image_raw'])]
    except (SourceError, BagError, ValueError) as err:
        raise DemoError(f'video {inputs.video}: {err}') from err
    return len(stamps), (stamps[-1] - stamps[0]) * 1e-9
