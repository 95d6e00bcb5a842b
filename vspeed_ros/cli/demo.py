"""
``demo``: the README's main command - a road replayed through the four node processes.

    demo [--video CLIP [--calibration ROAD.yaml] [--truth TRUTH.csv]] [--out out]

Without ``--video`` it renders the ``demo`` scene (``simulate``: 640x480,
10 s, vehicles in both directions, exact ground truth); either way the
video becomes a rosbag2 (``video_to_bag``), ``intake_node``, ``flow_node``,
``blob_node`` and ``speed_node`` are started as separate processes with
reliable QoS, and once the graph is connected ``bag_play`` replays the bag
into ``intake_node`` (``source: topic:/replay/image_raw``). A line is
printed for each vehicle as it leaves (from the report speed_node rewrites
on each finished vehicle); after SIGINT to the nodes (which flushes the
report) come the per-vehicle table and, with a truth file, the accuracy
table against the true speeds. ``out/`` receives the report (JSON + CSV),
the plots, the overlay video (every replayed frame with the tracks
speed_node published for it) and the node logs.
Every process runs with loopback-only discovery and the demo's own domain id.
"""

import argparse
import os
from pathlib import Path
import sys
import time

from vspeed_ros.cli.common import EXIT_INTERRUPTED, run_reporting_errors
from vspeed_ros.cli.demo_input import DemoError, EXIT_ERROR, make_bag, prepare_input
from vspeed_ros.cli.demo_lines import progress, VehicleFeed
from vspeed_ros.cli.demo_nodes import dds_environment, NODES, Processes, program, replay, \
    REPLAY_TOPIC, wait_connected, Watcher, write_node_parameters
from vspeed_ros.cli.demo_summary import summarize

__all__ = ['build_parser', 'main', 'REPLAY_TOPIC', 'run_demo', 'write_node_parameters']


def build_parser() -> argparse.ArgumentParser:
    """
    Build the command-line parser.

    Returns
    -------
    argparse.ArgumentParser
        The ``demo`` options.

    """
    parser = argparse.ArgumentParser(
        prog='demo',
        description='Render a road scene (or take your video), make it a rosbag2, start '
                    'intake_node, flow_node, blob_node and speed_node as separate processes, '
                    'replay the bag through them with bag_play, print each vehicle as it '
                    'leaves and, at the end, the measured against the true speeds; writes '
                    'the report (JSON + CSV), plots, the overlay video and the node logs '
                    'into --out.',
        epilog='Exit status: 0 on success, 1 on a bad input or a failed process (one line '
               'names it), 130 when interrupted. DDS stays on this machine '
               '(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on a domain id of its own.')
    parser.add_argument('--video', type=Path,
                        help='your own footage (video file or image folder) instead of the '
                             'rendered scene')
    parser.add_argument('--calibration', type=Path, metavar='ROAD.yaml',
                        help='road calibration of --video; without it speeds are image-space '
                             '(px/s)')
    parser.add_argument('--truth', type=Path, metavar='TRUTH.csv',
                        help='true speeds of --video (see estimate --truth) for the accuracy '
                             'table')
    parser.add_argument('--scene', default='demo',
                        help='preset or scene YAML rendered without --video (default demo)')
    parser.add_argument('--frames', type=int, default=None,
                        help="frames to render (default: the scene's)")
    parser.add_argument('--out', type=Path, default=Path('out'),
                        help='output folder (default out; its demo files are replaced)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default mcap)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='replay rate factor (default 1: the recorded timing)')
    parser.add_argument('--params', type=Path, metavar='PARAMS.yaml',
                        help='node parameter file (config/vspeed.yaml layout) given to every '
                             'node before the settings of the demo')
    parser.add_argument('--timeout', type=float, default=60.0, metavar='S',
                        help='longest wait for the nodes to start and connect (default 60)')
    return parser


def run_demo(args: argparse.Namespace) -> int:
    """
    Run every step of the demo.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options.

    Returns
    -------
    int
        Exit status.

    Raises
    ------
    DemoError
        On bad input or a failed process.

    """
    started = time.monotonic()
    out = args.out
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    inputs = prepare_input(args, out)
    bag = out / 'bag'
    if inputs.calibration is None:
        progress('no calibration: speeds will be image-space (px/s), not road speeds')
    frames, duration = make_bag(inputs, bag, args.storage)
    fps = (frames - 1) / duration if frames > 1 and duration > 0 else 30.0
    progress(f'bag {bag} ({args.storage}): {frames} images over {duration:.1f} s '
             f'(ready after {time.monotonic() - started:.1f} s)')
    report_path = out / 'report.json'
    # out/ is the demo's own: last run's report (and its rotated parts) goes.
    for stale in (report_path, report_path.with_suffix('.csv'), out / 'overlay.avi',
                  *out.glob('report-[0-9][0-9][0-9][0-9].json'), *out.glob('plots/*.png')):
        if stale.exists():
            stale.unlink()
    params = write_node_parameters(logs / 'demo_params.yaml', inputs.calibration, report_path,
                                   str(inputs.video))
    files = (['--params-file', str(args.params)] if args.params else []) \
        + ['--params-file', str(params)]
    procs = Processes(logs, os.environ)
    watcher = None
    try:
        progress(f'starting {", ".join(NODES)} (logs in {logs})')
        for name in NODES:
            procs.start(name, program(name) + ['--ros-args'] + files)
        watcher = Watcher()
        wait_connected(procs, watcher, args.timeout)
        progress(f'nodes connected (after {time.monotonic() - started:.1f} s); replaying '
                 f'{bag} at rate {args.rate:g}')
        feed = VehicleFeed(report_path)
        replay(procs, watcher, feed, bag, frames - 1, args)
        progress('stopping the nodes (SIGINT: speed_node ends the live tracks and writes '
                 'the report)')
        codes = procs.stop(NODES)
        failed = {n: c for n, c in codes.items() if c != 0}
        if failed:
            name = next(iter(failed))
            raise DemoError(f'{name} exited with status {failed[name]}: '
                            f'{procs.log_tail(name)}')
        feed.poll(when='still tracked at the end')
    finally:
        if watcher is not None:
            watcher.close()
        procs.close()
    return summarize(report_path, inputs, watcher, out, frames, fps, started)


def main(argv: list[str] | None = None) -> int:
    """
    Run the demo.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 on a bad input or a failed process (one line on
        stderr, no traceback), 130 when interrupted.

    """
    args = build_parser().parse_args(argv)
    if not args.rate > 0:
        print(f'demo: --rate must be > 0, got {args.rate}', file=sys.stderr)
        return EXIT_ERROR
    dds_environment(os.environ)
    try:
        # OSError: an output folder or file that cannot be written (the message names it).
        return run_reporting_errors('demo', lambda: run_demo(args), (DemoError, OSError),
                                    EXIT_ERROR, label='')
    except KeyboardInterrupt:
        report = args.out / 'report.json'
        print('demo: interrupted' + (f'; the report of what was tracked: {report}'
                                     if report.is_file() else ''), file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == '__main__':
    sys.exit(main())
