"""
What the ``demo`` leaves at the end: the tables, the plots and the overlay video.

Once the nodes have stopped, :func:`summarize` prints the per-vehicle table
and, with a truth file, the accuracy table, and writes the plots and the
overlay video (:func:`write_overlay`: every replayed frame with the tracks
speed_node published for it).
"""

from pathlib import Path
import time

import cv2

from vspeed_ros.cli.demo_input import DemoError, DemoInput, EXIT_OK
from vspeed_ros.cli.demo_lines import progress, read_report
from vspeed_ros.cli.demo_nodes import QOS_DEPTH, Watcher
from vspeed_ros.core.formats.tables import empty_vehicles
from vspeed_ros.core.output.overlay import draw_overlay
from vspeed_ros.core.output.plots import write_plots
from vspeed_ros.core.output.report import accuracy_table, format_accuracy_table, \
    format_vehicle_table, read_truth_csv
from vspeed_ros.ros.bag_io import iter_image_frames


def write_overlay(bag: Path, watcher: Watcher, units: str, path: Path, fps: float) -> int:
    """
    Draw the tracked vehicles on every replayed frame: the overlay video.

    Each frame of the bag gets the ``vehicles`` table speed_node published
    for its stamp (ids, tracked points, live speeds), the trail of each
    track so far and the frame's blobs (grey boxes), drawn with
    :func:`vspeed_ros.core.output.overlay.draw_overlay`.

    Parameters
    ----------
    bag : pathlib.Path
        The replayed bag.
    watcher : Watcher
        Its tables by stamp.
    units : str
        ``'m'`` or ``'px'`` (labels in km/h or px/s).
    path : pathlib.Path
        Video to write (MJPG AVI).
    fps : float
        Frame rate of its header.

    Returns
    -------
    int
        Frames written.

    """
    trails: dict[int, list[tuple[float, float]]] = {}
    writer = None
    written = 0
    try:
        for frame in iter_image_frames(bag, '/image_raw'):
            key = int(round(frame.stamp * 1e9))
            vehicles = watcher.vehicles.get(key, empty_vehicles())
            for row in vehicles:
                trails.setdefault(int(row['id']), []).append((float(row['u']), float(row['v'])))
            image = draw_overlay(frame.image, vehicles, trails=trails,
                                 blobs=watcher.blobs.get(key), units=units)
            if writer is None:
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps,
                                         (image.shape[1], image.shape[0]))
            writer.write(image)
            written += 1
    finally:
        if writer is not None:
            writer.release()
    return written


def summarize(report_path: Path, inputs: DemoInput, watcher: Watcher, out: Path,
              frames: int, fps: float, started: float) -> int:
    """
    Print the tables and write the plots once the nodes have stopped.

    Parameters
    ----------
    report_path : pathlib.Path
        speed_node's report JSON.
    inputs : DemoInput
        The input (its truth file, if any).
    watcher : Watcher
        The closed watcher (the tracked tables).
    out : pathlib.Path
        Output folder.
    frames : int
        Images in the bag.
    fps : float
        Frame rate of the bag.
    started : float
        ``time.monotonic()`` at the start.

    Returns
    -------
    int
        Exit status.

    Raises
    ------
    DemoError
        When speed_node wrote no valid report, or the truth file is bad.

    """
    report = read_report(report_path)
    if report is None:
        raise DemoError(f'speed_node wrote no report {report_path} '
                        f'(log {out / "logs" / "speed_node.log"})')
    print(f'\n{len(report["vehicles"])} vehicles; speed_node tracked {watcher.tables} of the '
          f'{frames - 1} frames with flow ({frames} images replayed)')
    if watcher.tables < frames - 1:
        print(f'warning: {frames - 1 - watcher.tables} frames did not reach speed_node (a '
              f'node fell more than {QOS_DEPTH} frames behind); try --rate 0.5')
    print(format_vehicle_table(report))
    if report.get('units') == 'px':
        print('no calibration: speeds are image-space (px/s), not road speeds')
    if inputs.truth is not None:
        try:
            truth = read_truth_csv(inputs.truth)
        except ValueError as err:
            raise DemoError(f'truth {inputs.truth}: {err}') from err
        if report.get('units') == 'px':
            print('no accuracy table: image-space speeds cannot be compared with road speeds')
        else:
            print(f'\nmeasured (speed_node) against true speeds ({inputs.truth}):')
            table = accuracy_table(report['vehicles'], truth)
            print(format_accuracy_table(table))
            matched = {row['id'] for row in table['rows']}
            extra = [v['id'] for v in report['vehicles'] if v['id'] not in matched]
            if extra:
                print(f'tracks matched to no true vehicle: '
                      f'{", ".join(str(i) for i in extra)}')
    else:
        print('no truth file: no accuracy table')
    plots = write_plots(report, out / 'plots', overwrite=True)  # out/ is the demo's own
    print(f'\nreport: {report_path} and {report_path.with_suffix(".csv")}')
    print(f'plots: {len(plots)} PNG files in {out / "plots"}')
    overlay = out / 'overlay.avi'
    count = write_overlay(out / 'bag', watcher, report.get('units', 'm'), overlay, fps)
    print(f'overlay video: {overlay} ({count} frames; the tracks speed_node published)')
    print(f'node logs: {out / "logs"}; bag: {out / "bag"}')
    progress(f'done in {time.monotonic() - started:.0f} s')
    return EXIT_OK
