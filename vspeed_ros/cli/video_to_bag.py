"""
video_to_bag: a video (or image folder, or simulate output) -> a rosbag2 of image_raw.

Each frame becomes a ``sensor_msgs/Image`` (bgr8, or mono8 with
``--grayscale``) on ``/image_raw`` with ``header.stamp`` = the frame's
presentation time (see :mod:`vspeed_ros.core.intake.sources`) plus ``--start-time``;
the log time is the same stamp, so a replay keeps the video's timing. With a
calibration, a ``sensor_msgs/CameraInfo`` with the same header goes on
``/camera_info`` for every frame. No rclpy: messages are serialised with
rosbags.
"""

import argparse
from pathlib import Path
import sys

import cv2

from vspeed_ros.cli.common import run_reporting_errors
from vspeed_ros.core.intake.decoder import BACKENDS
from vspeed_ros.core.intake.sources import open_source, prepare_image, SourceError, VIDEO_SUFFIXES
from vspeed_ros.core.output.output_files import check_writable
from vspeed_ros.ros.bag_io import absolute, BagError, BagWriter, camera_info_cdr, image_cdr, \
    STORAGES
from vspeed_ros.ros.codec import camera_info_fields

#: Calibration files looked for in a directory input, in this order.
SIMULATE_CALIBRATIONS = ('calibration.yaml', 'calibration_extrinsics.yaml',
                         'calibration_points.yaml')


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser of video_to_bag.

    Returns
    -------
    argparse.ArgumentParser
        The parser.

    """
    parser = argparse.ArgumentParser(
        prog='video_to_bag',
        description='Turn a video file (any format OpenCV reads), an image folder/glob, or a '
                    'simulate output directory into a rosbag2 with image_raw (and '
                    "camera_info when a calibration is given) at the video's timing.",
        epilog='example: video_to_bag clip.mp4 -o clip_bag --calibration road.yaml')
    parser.add_argument('input', help='video file, image folder or glob, or a directory with '
                                      'one video (simulate output)')
    parser.add_argument('-o', '--output', required=True, help='bag directory to create')
    parser.add_argument('-c', '--calibration', default='',
                        help='calibration YAML for camera_info (default for a directory: its '
                             'calibration.yaml or calibration_extrinsics.yaml, else none)')
    parser.add_argument('-s', '--storage', choices=sorted(STORAGES), default='mcap',
                        help='storage format (default mcap)')
    parser.add_argument('--topic', default='/image_raw', help='image topic (default /image_raw)')
    parser.add_argument('--info-topic', default='/camera_info',
                        help='camera_info topic (default /camera_info)')
    parser.add_argument('--frame-id', default='camera', help='header.frame_id (default camera)')
    parser.add_argument('--start-time', type=float, default=0.0, metavar='S',
                        help='seconds added to every presentation time (default 0)')
    parser.add_argument('--start-frame', type=int, default=0, help='first frame (default 0)')
    parser.add_argument('--end-frame', type=int, default=-1,
                        help='stop before this frame (default -1: to the end)')
    parser.add_argument('--fps', type=float, default=0.0,
                        help='frame rate for images, or to override the video header '
                             "(default 0: the header's; 30 for images)")
    parser.add_argument('--width', type=int, default=0, help='resize width (0 = keep)')
    parser.add_argument('--height', type=int, default=0, help='resize height (0 = keep)')
    parser.add_argument('--grayscale', action='store_true', help='write mono8 images')
    parser.add_argument('--decoder', choices=BACKENDS, default='pyav',
                        help='decoder of a video file, in a child process (default pyav; '
                             'opencv is the fallback)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def resolve_input(path: str, calibration: str) -> tuple[str, str]:
    """
    Find the video and calibration of a simulate output directory.

    Parameters
    ----------
    path : str
        The input as given.
    calibration : str
        The calibration as given ('' for none).

    Returns
    -------
    tuple of str
        The source to open and the calibration path ('' for none).

    Raises
    ------
    ValueError
        A directory with several videos.

    """
    directory = Path(path)
    if not directory.is_dir():
        return path, calibration
    videos = sorted(p for p in directory.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES)
    if len(videos) > 1:
        raise ValueError(f'input {path}: several videos ({", ".join(p.name for p in videos)}); '
                         f'give one')
    if not calibration:
        # simulate writes calibration_<variant>.yaml; these two carry intrinsics.
        for name in SIMULATE_CALIBRATIONS:
            if (directory / name).is_file():
                calibration = str(directory / name)
                break
    return (str(videos[0]) if videos else path), calibration


def convert(options: argparse.Namespace) -> dict[str, int]:
    """
    Write the bag.

    Parameters
    ----------
    options : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    dict
        Messages written per topic.

    Raises
    ------
    ValueError
        Bad input, calibration or output (SourceError, BagError).

    """
    # The bag directory is checked before any frame is read.
    check_writable(options.output, directory=True, what='-o/--output')
    if Path(options.output).exists():
        raise ValueError(f'{options.output}: exists (-o/--output names a new bag directory)')
    source_path, calibration = resolve_input(options.input, options.calibration)
    info = None
    if calibration:
        try:
            info = camera_info_fields(calibration)
        except ValueError as err:
            raise ValueError(f'calibration {calibration}: {err}') from err
    if options.start_time < 0:
        raise ValueError(f'--start-time must be >= 0, got {options.start_time}')
    source = open_source(source_path, start_frame=options.start_frame,
                         end_frame=options.end_frame, fps=options.fps, decoder=options.decoder)
    topic = absolute(options.topic)
    info_topic = absolute(options.info_topic)
    encoding = 'mono8' if options.grayscale else 'bgr8'
    with BagWriter(options.output, options.storage) as writer:
        writer.add_topic(topic, 'sensor_msgs/msg/Image')
        if info is not None:
            writer.add_topic(info_topic, 'sensor_msgs/msg/CameraInfo')
        for frame in source:
            image = prepare_image(frame.image, width=options.width, height=options.height,
                                  grayscale=options.grayscale)
            if image.ndim == 2 and encoding == 'bgr8':
                image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            stamp_ns = int(round((options.start_time + frame.stamp) * 1e9))
            writer.write(topic, stamp_ns, image_cdr(image, encoding, stamp_ns, options.frame_id))
            if info is not None:
                writer.write(info_topic, stamp_ns,
                             camera_info_cdr(info, stamp_ns, options.frame_id))
            if not options.quiet and writer.counts[topic] % 100 == 0:
                print(f'video_to_bag: {writer.counts[topic]} frames', file=sys.stderr)
        if writer.counts[topic] == 0:
            raise ValueError(f'input {options.input}: no frame could be read')
        return dict(writer.counts)


def main(args: list[str] | None = None) -> int:
    """
    Run video_to_bag.

    Parameters
    ----------
    args : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 on bad input (one line on stderr, no traceback).

    """
    options = build_parser().parse_args(args)

    def convert_and_summarise() -> int:
        counts = convert(options)
        if not options.quiet:
            summary = ', '.join(f'{t}: {n}' for t, n in counts.items())
            print(f'video_to_bag: wrote {options.output} ({options.storage}; {summary})',
                  file=sys.stderr)
        return 0

    return run_reporting_errors(
        'video_to_bag', convert_and_summarise, (SourceError, BagError, ValueError), 1,
        label='', interrupted=f'interrupted; {options.output} closed with the frames so far')


if __name__ == '__main__':
    sys.exit(main())
