"""
Speed accuracy and throughput of the estimate pipeline on rendered scenes.

Renders the simulator's scenes (``demo``, ``highway`` and a Table 1 replica
run) into a temporary folder, runs the per-frame pipeline with each measured
point and prints, per scene and point, the mean / median / 95th-percentile
speed error against the truth, the vehicles matched and the frames per
second of the pipeline. Not a test: numbers for docs/estimate.md.

    python bench/estimate_accuracy.py [--scenes demo highway] [--frames N]
"""

import argparse
from pathlib import Path
import sys
import tempfile
import time

from vspeed_ros.cli.simulate import main as simulate_main
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.intake.sources import VideoFileSource
from vspeed_ros.core.output.report import accuracy_table, build_report, read_truth
from vspeed_ros.core.pipeline.frame_pipeline import MotionPipeline
from vspeed_ros.core.tracking.measure_point import MEASURE_POINTS

# Centre height of the scenes' vehicles for centroid_at_height, metres.
HEIGHTS = {'replica_single_3': 0.0325}


def measure(folder: Path, point: str, height: float) -> tuple[dict, float]:
    """
    Run the pipeline over a rendered scene.

    Parameters
    ----------
    folder : pathlib.Path
        Output of ``simulate``.
    point : str
        Measured point.
    height : float
        ``tracking.point_height_m``.

    Returns
    -------
    tuple
        The accuracy summary and the frames per second of the pipeline.

    """
    cal = load_calibration(folder / 'calibration_extrinsics.yaml')
    pipeline = MotionPipeline({'tracking.measure_point': point,
                               'tracking.point_height_m': height}, cal.mapping)
    entries, frames = [], 0
    start = time.perf_counter()
    for frame in VideoFileSource(folder / 'video.avi'):
        result = pipeline.process(frame)
        entries.extend(pipeline.tracking.vehicle_entry(h) for h in result.finished)
        frames += 1
    entries.extend(pipeline.tracking.vehicle_entry(h) for h in pipeline.finish())
    fps = frames / (time.perf_counter() - start)
    report = build_report(str(folder), None, frames, None, entries)
    return accuracy_table(report['vehicles'], read_truth(folder / 'truth.json'))['summary'], fps


def main() -> int:
    """
    Run the benchmark.

    Returns
    -------
    int
        Exit status.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenes', nargs='+', default=['replica_single_3', 'demo', 'highway'])
    parser.add_argument('--frames', type=int, default=0, help='frames per scene (0: all)')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for scene in args.scenes:
            folder = Path(tmp) / scene
            extra = ['--frames', str(args.frames)] if args.frames else []
            if simulate_main([scene, '-o', str(folder)] + extra) != 0:
                return 1
            for point in MEASURE_POINTS:
                s, fps = measure(folder, point, HEIGHTS.get(scene, 0.7))
                print(f'{scene:18s} {point:19s} matched {s["matched"]}/'
                      f'{s["matched"] + s["missed"]}  % error mean {s["mean_pct_error"]} '
                      f'median {s["median_pct_error"]} p95 {s["p95_pct_error"]}  '
                      f'{fps:.1f} frames/s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
