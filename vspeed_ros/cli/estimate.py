"""
``estimate``: vehicle speeds from a video, an image sequence or a rosbag2.

Runs the same per-frame pipeline as the nodes (flow, motion mask, blobs,
tracking on the road, speed over the well-measured span), as fast as the
machine allows and without dropping a frame; prints one line per vehicle and
writes the report JSON, CSV, plots and overlay video on request.
"""

import argparse
import contextlib
import math
from pathlib import Path
import signal
import sys
import time
from typing import Any, Iterable

import cv2

from vspeed_ros.cli.common import EXIT_INTERRUPTED, run_reporting_errors
from vspeed_ros.core.camera.calibration import check_image_size, load_calibration
from vspeed_ros.core.intake.decoder import BACKENDS, start_ahead
from vspeed_ros.core.intake.sources import ImageSequenceSource, SourceError, VideoFileSource
from vspeed_ros.core.output.output_files import atomic_output, check_writable, OutputPathError
from vspeed_ros.core.output.plots import write_plots
from vspeed_ros.core.output.report import accuracy_table, build_report, format_accuracy_table, \
    format_vehicle_table, read_truth, validate_report, write_report_json, \
    write_vehicles_csv
from vspeed_ros.core.pipeline.frame_pipeline import MotionPipeline
from vspeed_ros.core.pipeline.params import load_params_yaml, validate_params
from vspeed_ros.core.pipeline.process_setup import setup_frame_process
from vspeed_ros.core.tracking.measure_point import road_plane_fallback

# Exit statuses.
EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2
# Seconds between progress lines.
_PROGRESS_S = 1.0
# Suffixes of rosbag2 storage files.
_BAG_SUFFIXES = ('.mcap', '.db3')


class EstimateError(Exception):
    """A problem with an input; the message is one line naming it."""


def build_parser() -> argparse.ArgumentParser:
    """
    Return the command-line parser.

    Returns
    -------
    argparse.ArgumentParser
        The ``estimate`` options.

    """
    parser = argparse.ArgumentParser(
        prog='estimate',
        description='Track vehicles and estimate their speeds and directions from a fixed '
                    'traffic camera: optical flow, motion mask, blobs, tracking on the road '
                    '(through --calibration), speed over the part of each track that is '
                    'measured well. Prints one line per vehicle; writes the report JSON '
                    '(--report), a CSV (--csv), plots (--plots) and an overlay video '
                    '(--overlay). Without --calibration, trajectories and speeds are in image '
                    'space (pixels, px/s).',
        epilog='Exit status: 0 on success, 1 on a bad input (a one-line message names it; '
               'a report already computed is still written), 2 on bad options, 130 when '
               'interrupted.')
    parser.add_argument('input', metavar='INPUT',
                        help='video file, image directory or glob (quote it), or rosbag2 '
                             '(directory, .mcap or .db3; sensor_msgs/Image or CompressedImage)')
    parser.add_argument('--calibration', metavar='ROAD.yaml',
                        help='road calibration (see calibrate); without it speeds are in px/s')
    parser.add_argument('--report', metavar='OUT.json', help='write the report JSON')
    parser.add_argument('--csv', metavar='OUT.csv', help='write one CSV row per vehicle')
    parser.add_argument('--plots', metavar='DIR',
                        help='write trajectory and speed plots (PNG) into DIR')
    parser.add_argument('--overlay', metavar='OUT.avi',
                        help='write the frames with boxes, ids, trajectories and speeds (MJPG)')
    parser.add_argument('--params', metavar='PARAMS.yaml',
                        help='pipeline parameters, ROS 2 parameter file layout '
                             '(config/vspeed.yaml)')
    parser.add_argument('--topic', metavar='NAME',
                        help='image topic of a bag (default: its only image topic)')
    parser.add_argument('--truth', metavar='TRUTH.csv',
                        help='measured speeds: a CSV (id, or a time or frame window, and '
                             'speed_mps or speed_kmh, e.g. the truth.csv of simulate) or the '
                             'truth.json of simulate (matched by position); prints the '
                             'accuracy table')
    parser.add_argument('--fps', type=float, default=0.0,
                        help='frame rate of an image directory, or to override a video '
                             "header (default: the video's, 30 for images)")
    parser.add_argument('--decoder', choices=BACKENDS, default='pyav',
                        help='decoder of a video file, run in a child process so a crash on a '
                             'bad file ends the run with a message and the report so far: '
                             'pyav (default) or opencv (the fallback)')
    parser.add_argument('--force', action='store_true',
                        help='overwrite output files that exist')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def _is_bag(path: Path) -> bool:
    return (path.is_dir() and (path / 'metadata.yaml').is_file()) or (
        path.is_file() and path.suffix in _BAG_SUFFIXES)


def _is_video_file(path: Path) -> bool:
    """Tell whether INPUT is read as a video file (a file that is not a bag)."""
    return path.is_file() and not _is_bag(path)


def open_input(spec: str, topic: str | None, fps: float,
               decoder: str = 'pyav') -> tuple[Iterable, dict[str, Any]]:
    """
    Open INPUT as an iterable of Frames.

    Parameters
    ----------
    spec : str
        Video file, image directory or glob, or bag.
    topic : str or None
        Image topic of a bag.
    fps : float
        Frame rate for images (0: the default) or a video override.
    decoder : str, optional
        Decoder of a video file (``'pyav'`` or ``'opencv'``).

    Returns
    -------
    frames : iterable of Frame
        The frames.
    info : dict
        ``kind`` ('video', 'images', 'bag'), ``fps`` (nominal or None),
        ``total`` (frame count or None), ``source`` (the object, for its
        drop counters).

    Raises
    ------
    EstimateError
        Naming INPUT and the problem.

    """
    path = Path(spec)
    try:
        if _is_bag(path):
            # Bags are read through rosbags, imported only when needed.
            from vspeed_ros.ros.bag_io import BagError, iter_image_frames
            try:
                frames = iter_image_frames(path, topic)
            except BagError as err:
                raise EstimateError(str(err)) from err
            return frames, {'kind': 'bag', 'fps': None, 'total': frames.count,
                            'source': frames}
        if topic:
            raise EstimateError(f'{spec}: --topic is for bags, and this is not a bag')
        if _is_video_file(path):
            # Nothing of the file is opened in this process: the decoder child
            # probes it (its header's frame count too).
            source = VideoFileSource(path, fps=fps, decoder=decoder)
            total = source.frame_count
            return source, {'kind': 'video', 'fps': source.fps,
                            'total': total if total > 0 else None, 'source': source}
        if path.is_dir() or any(c in spec for c in '*?['):
            source = ImageSequenceSource(spec, **({'fps': fps} if fps > 0 else {}))
            return source, {'kind': 'images', 'fps': source.fps, 'total': len(source.files),
                            'source': source}
    except SourceError as err:
        raise EstimateError(str(err)) from err
    raise EstimateError(f'{spec}: no such file, directory or bag')


class _Progress:
    """Progress lines on stderr, at most one per second."""

    def __init__(self, total: int | None, quiet: bool) -> None:
        self.total = total
        self.quiet = quiet
        self.start = time.monotonic()
        self.last = self.start

    def update(self, done: int, vehicles: int, force: bool = False) -> None:
        now = time.monotonic()
        if self.quiet or (not force and now - self.last < _PROGRESS_S):
            return
        self.last = now
        rate = done / max(now - self.start, 1e-9)
        of = f'/{self.total}' if self.total else ''
        print(f'estimate: frame {done}{of}, {rate:.1f} frames/s, {vehicles} vehicles',
              file=sys.stderr, flush=True)


def _overlay_writer(path: Path, fps: float, image: Any) -> Any:
    height, width = image.shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (width, height))
    if not writer.isOpened():
        raise EstimateError(f'{path}: cannot write an MJPG video there')
    return writer


def run(args: argparse.Namespace) -> int:
    """
    Run the estimate and write its outputs.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.

    Returns
    -------
    int
        Exit status.

    """
    targets = [getattr(args, name) for name in ('report', 'csv', 'overlay')]
    if args.plots and Path(args.plots).is_dir():
        targets += sorted(Path(args.plots).glob('*.png'))
    # Refuse, before any work, every output that cannot be written (a folder that is a
    # file, a read-only file system, a file where a folder is wanted) ...
    try:
        for option in ('report', 'csv', 'overlay'):
            if getattr(args, option):
                check_writable(getattr(args, option), what=f'--{option}')
        if args.plots:
            check_writable(args.plots, directory=True, what='--plots')
    except OutputPathError as err:
        raise EstimateError(str(err)) from err
    # ... and every output that exists and is not ours.
    for target in filter(None, targets):
        if Path(target).exists() and not args.force:
            raise EstimateError(f'{target}: exists (use --force to overwrite)')
    try:
        params = load_params_yaml(args.params) if args.params else validate_params({})
    except ValueError as err:
        raise EstimateError(str(err)) from err
    calibration = None
    if args.calibration:
        try:
            calibration = load_calibration(args.calibration)
        except (ValueError, OSError) as err:
            # load_calibration's messages already start with the file name.
            raise EstimateError(str(err)) from err
    truth = None
    if args.truth:
        try:
            truth = read_truth(args.truth)
        except ValueError as err:
            raise EstimateError(str(err)) from err
    if calibration is not None:
        params, warning = road_plane_fallback(params, calibration.camera is not None)
        if warning is not None:
            print(f'estimate: WARNING: {args.calibration}: {warning}', file=sys.stderr)
    if _is_video_file(Path(args.input)):
        # The decoder child starts (Python, PyAV: 0.2 s) while the pipeline is built.
        start_ahead(args.decoder)
    pipeline = MotionPipeline(params, None if calibration is None else calibration.mapping)
    frames, info = open_input(args.input, args.topic, args.fps, args.decoder)
    tracking = pipeline.tracking
    if calibration is None and not args.quiet:
        print('estimate: no --calibration: tracking in image space, distances in px and '
              'speeds in px/s', file=sys.stderr)
    progress = _Progress(info['total'], args.quiet)
    entries: list[dict] = []
    n_frames, first_stamp, last_stamp = 0, math.nan, math.nan
    error: BaseException | None = None
    status = EXIT_OK
    # The overlay is written to a temporary file and renamed when the run ends
    # (also when it is interrupted: the frames so far are a valid video).
    overlay = atomic_output(args.overlay, args.force) if args.overlay \
        else contextlib.nullcontext()
    with overlay as overlay_tmp:
        writer = None
        try:
            for frame in frames:
                if n_frames == 0:
                    height, width = frame.image.shape[:2]
                    if calibration is not None:
                        try:
                            check_image_size(calibration, width, height)
                        except ValueError as err:
                            raise EstimateError(f'{args.input}: does not match calibration '
                                                f'{args.calibration}: {err}') from err
                    first_stamp = frame.stamp
                n_frames += 1
                if math.isfinite(frame.stamp):
                    last_stamp = frame.stamp if not math.isfinite(last_stamp) else max(
                        last_stamp, frame.stamp)
                result = pipeline.process(frame)
                entries.extend(tracking.vehicle_entry(h) for h in result.finished)
                if args.overlay and not result.dropped:
                    if writer is None:
                        fps = info['fps'] or 30.0
                        writer = _overlay_writer(overlay_tmp, fps, frame.image)
                    writer.write(tracking.draw(frame.image, result.vehicles, result.blobs))
                progress.update(n_frames, len(tracking.tracker.live_histories))
        except KeyboardInterrupt:
            status = EXIT_INTERRUPTED
            error = EstimateError(f'{args.input}: interrupted after {n_frames} frames')
        except (EstimateError, ValueError, OSError) as err:
            status = EXIT_ERROR
            error = err if isinstance(err, EstimateError) else EstimateError(
                f'{args.input}: {err}')
        finally:
            if writer is not None:
                writer.release()
    if n_frames == 0:
        # Nothing computed: no report to keep.
        why = getattr(info['source'], 'last_error', '')
        raise error or EstimateError(f'{args.input}: no frames could be read'
                                     + (f' (last problem: {why})' if why else ''))
    entries.extend(tracking.vehicle_entry(h) for h in pipeline.finish())
    progress.update(n_frames, 0, force=True)
    fps = info['fps']
    if fps is None and n_frames > 1 and last_stamp > first_stamp:
        fps = (n_frames - 1) / (last_stamp - first_stamp)
    counts = tracking.timebase.counts
    if counts.dropped and not args.quiet:
        print(f'estimate: {counts.dropped} frames dropped for their stamps '
              f'({counts.duplicate} duplicate, {counts.backward} backward, '
              f'{counts.invalid} invalid)', file=sys.stderr)
    cal_block = None if calibration is None else {
        'mode': calibration.mode,
        'reprojection_error_px': (math.nan if calibration.reprojection_error_px is None
                                  else calibration.reprojection_error_px)}
    report = build_report(args.input, fps, n_frames, cal_block, entries,
                          units=tracking.units,
                          stamps={'accepted': counts.accepted, 'duplicate': counts.duplicate,
                                  'backward': counts.backward, 'reset': counts.reset,
                                  'invalid': counts.invalid})
    validate_report(report)
    _write_outputs(args, report)
    print(format_vehicle_table(report))
    if truth is not None:
        print()
        print(format_accuracy_table(accuracy_table(report['vehicles'], truth)))
    if error is not None:
        print(f'estimate: error: {error}', file=sys.stderr)
        return status
    return EXIT_OK


def _write_outputs(args: argparse.Namespace, report: dict) -> None:
    try:
        if args.report:
            write_report_json(args.report, report, overwrite=args.force)
        if args.csv:
            write_vehicles_csv(args.csv, report, overwrite=args.force)
        if args.plots:
            write_plots(report, args.plots, overwrite=args.force)
    except OSError as err:
        message = f'{err.filename}: cannot write ({err.strerror})' if err.filename else str(err)
        raise EstimateError(message) from err


def main(argv: list[str] | None = None) -> int:
    """
    Run ``estimate`` (console entry point).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 1 bad input, 2 bad options, 130 interrupted.

    """
    args = build_parser().parse_args(argv)
    setup_frame_process()
    # SIGTERM (a service manager, `timeout`) ends the run like Ctrl-C: the report so far
    # is written.
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return run_reporting_errors('estimate', lambda: run(args), (EstimateError,), EXIT_ERROR,
                                    interrupted='interrupted')
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminate(signum: int, frame: Any) -> None:
    """Turn SIGTERM into KeyboardInterrupt (handled like Ctrl-C)."""
    raise KeyboardInterrupt


if __name__ == '__main__':
    sys.exit(main())
