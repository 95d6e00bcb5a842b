#!/usr/bin/env python3
"""
Benchmark of video decoding: the contained decoder against ``cv2.VideoCapture``.

Not a test. Writes a 640x480 H.264 clip (PyAV's libx264, or mpeg4 when this
PyAV has no H.264 encoder: the table says which) of textured moving content
into a temporary folder, then decodes it to BGR frames in these ways:

- ``cv2.VideoCapture`` in this process (the baseline);
- :class:`vspeed_ros.core.intake.sources.VideoFileSource` with ``decoder='pyav'``
  (PyAV in a child process, swscale's BGR frames over shared memory: what
  estimate and intake_node use);
- the same, as ``estimate`` runs it: the child started ahead
  (:func:`~vspeed_ros.core.intake.decoder.start_ahead`), then as much time
  as ``estimate`` takes to build its pipeline in a fresh process (measured
  once at the start), the pass timed from there;
- the same with ``decoder='opencv'`` (BGR frames over shared memory);
- PyAV in this process (decoding and swscale's BGR, without a child).

Every round times one pass of each way, in an order that rotates from round
to round, and each way's ratio to the baseline is taken within the round, so
that load which comes and goes on a shared machine touches both sides of a
ratio alike; the tables give the median over ``--repeats`` rounds and the
spread (lowest to highest). What is measured, per pass:

- steady state, wall: ms per frame from the first frame to the last (the
  start-up excluded);
- steady state, CPU: this process's CPU time and the decoder child's
  (``getrusage``) per frame, less the CPU of a child that only starts,
  probes the file and stops (measured in the same round);
- whole pass, wall: from creating the reader to its last frame, start-up
  (a fresh Python importing PyAV, opening the file, the first frame)
  included.

A second table (``--work-ms``) times the same ways with a consumer that
works on each frame (that many ms of OpenCV filtering, as the pipeline's
flow step would): in-process decoding adds its time to the work, while the
child decodes the next frames during it. ``--json`` writes every number.
"""

import argparse
from fractions import Fraction
import json
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Callable, Iterator

import av
import cv2
import numpy as np

from vspeed_ros.core.intake.decoder import start_ahead
from vspeed_ros.core.intake.sources import VideoFileSource

WIDTH, HEIGHT, FPS = 640, 480, 25
#: The issue's cost target: the contained decoder at most this times cv2.VideoCapture.
TARGET_RATIO = 1.2
#: The contained decoder as estimate runs it: its child started while the pipeline is built.
AHEAD = 'VideoFileSource pyav (ahead)'


def write_clip(path: Path, frames: int) -> str:
    """
    Write the test clip: a noise texture panning under a moving bright box.

    Parameters
    ----------
    path : pathlib.Path
        Output ``.mp4``.
    frames : int
        Frame count.

    Returns
    -------
    str
        The encoder used (``'libx264'`` or ``'mpeg4'``).

    """
    codec = 'libx264' if 'libx264' in av.codecs_available else 'mpeg4'
    rng = np.random.default_rng(1)
    texture = cv2.GaussianBlur(rng.integers(0, 256, (HEIGHT, 2 * WIDTH, 3), np.uint8),
                               (5, 5), 0)
    with av.open(str(path), 'w') as container:
        stream = container.add_stream(codec, rate=FPS)
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, 'yuv420p'
        stream.codec_context.time_base = Fraction(1, FPS)
        if codec == 'libx264':
            stream.options = {'preset': 'veryfast', 'crf': '23'}
        for k in range(frames):
            shift = (4 * k) % WIDTH
            image = np.ascontiguousarray(texture[:, shift:shift + WIDTH])
            x = 20 + (5 * k) % (WIDTH - 120)
            image[200:260, x:x + 100] = 255
            frame = av.VideoFrame.from_ndarray(image, format='bgr24')
            frame.pts = k
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return codec


def opencv_frames(path: Path) -> Iterator[np.ndarray]:
    """Yield the BGR frames of ``cv2.VideoCapture``."""
    capture = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, image = capture.read()
            if not ok:
                return
            yield image
    finally:
        capture.release()


def pyav_frames(path: Path) -> Iterator[np.ndarray]:
    """Yield the BGR frames of PyAV in this process (one thread, as in the child)."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = 'NONE'
        for frame in container.decode(stream):
            yield frame.to_ndarray(format='bgr24')


def source_frames(decoder: str) -> Callable[[Path], Iterator[np.ndarray]]:
    """Return a reader through VideoFileSource with ``decoder``."""
    def frames(path: Path) -> Iterator[np.ndarray]:
        for frame in VideoFileSource(path, decoder=decoder):
            yield frame.image
    return frames


def pipeline_build_s(repeats: int = 3) -> float:
    """
    Return how long ``estimate`` takes to build its pipeline, in a fresh Python (median).

    That is the time ``estimate`` gives a decoder child started ahead
    (:func:`start_ahead`) before it opens the video: the defaults'
    :class:`MotionPipeline`, built once per process (later builds in this
    process would find its modules imported and its kernels loaded).
    """
    code = ('import time; from vspeed_ros.core.pipeline.frame_pipeline import MotionPipeline; '
            'from vspeed_ros.core.pipeline.params import validate_params; '
            't = time.perf_counter(); MotionPipeline(validate_params({}), None); '
            'print(time.perf_counter() - t)')
    times = [float(subprocess.run([sys.executable, '-c', code], check=True, text=True,
                                  capture_output=True).stdout) for _ in range(repeats)]
    return statistics.median(times)


#: Seconds estimate spends building its pipeline (set in main).
OVERLAP_S = [0.0]


def start_child_as_estimate_does() -> None:
    """Start the child ahead, then let as much time pass as estimate's pipeline build takes."""
    start_ahead('pyav')
    time.sleep(OVERLAP_S[0])


WAYS = {
    'cv2.VideoCapture (in-process)': opencv_frames,
    'VideoFileSource pyav (child)': source_frames('pyav'),
    AHEAD: source_frames('pyav'),
    'VideoFileSource opencv (child)': source_frames('opencv'),
    'PyAV in-process': pyav_frames,
}
#: What a way does before its pass is timed.
BEFORE = {AHEAD: start_child_as_estimate_does}


def cpu_seconds() -> float:
    """Return the CPU time (user + system) of this process and its reaped children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def startup_cpu(path: Path, decoder: str) -> float:
    """Return the CPU seconds of a decoder child that starts, probes and stops."""
    cpu0 = cpu_seconds()
    VideoFileSource(path, decoder=decoder).close()
    return cpu_seconds() - cpu0


def make_work(ms: float) -> Callable[[np.ndarray], None]:
    """
    Return a per-frame consumer that filters the frame for about ``ms`` ms.

    The number of 9x9 Gaussian blurs of the gray frame is calibrated once
    on a 640x480 frame.
    """
    image = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    start = time.perf_counter()
    for _ in range(20):
        cv2.GaussianBlur(gray, (9, 9), 0)
    one = (time.perf_counter() - start) / 20
    rounds = max(1, round(ms / 1000.0 / one))

    def work(frame: np.ndarray) -> None:
        small = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        for _ in range(rounds):
            cv2.GaussianBlur(small, (9, 9), 0)
    return work


def time_pass(reader: Callable[[Path], Iterator[np.ndarray]], path: Path,
              work: Callable[[np.ndarray], None] | None = None) -> dict:
    """
    Decode the clip once.

    Returns
    -------
    dict
        ``frames``, ``pass_s`` (whole pass), ``steady_s`` (first frame to
        last), ``cpu_s`` (the pass, the child's included) and ``frame10``
        (a copy of frame 10).

    """
    cpu0 = cpu_seconds()
    start = time.perf_counter()
    first = None
    count, frame10 = 0, None
    for image in reader(path):
        if first is None:
            first = time.perf_counter()
        if count == 10:
            frame10 = image.copy()
        if work is not None:
            work(image)
        count += 1
    end = time.perf_counter()
    return {'frames': count, 'pass_s': end - start, 'steady_s': end - first,
            'cpu_s': cpu_seconds() - cpu0, 'frame10': frame10}


def run_rounds(clip: Path, repeats: int,
               work: Callable[[np.ndarray], None] | None = None) -> dict[str, list[dict]]:
    """
    Time ``repeats`` rounds of every way, the order rotated each round.

    Returns
    -------
    dict
        Per way, its passes (see :func:`time_pass`) in round order, each
        with ``startup_cpu_s`` (0 for in-process ways) when ``work`` is None.

    """
    names = list(WAYS)
    passes: dict[str, list[dict]] = {name: [] for name in names}
    for r in range(repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:
            if name in BEFORE:
                BEFORE[name]()
            result = time_pass(WAYS[name], clip, work)
            result['startup_cpu_s'] = 0.0
            for decoder in ('pyav', 'opencv'):
                if work is None and f'VideoFileSource {decoder}' in name:
                    if name in BEFORE:
                        BEFORE[name]()
                    result['startup_cpu_s'] = startup_cpu(clip, decoder)
            passes[name].append(result)
    return passes


def summary(values: list[float]) -> dict:
    """Return the median, lowest and highest of ``values``."""
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values)}


def spread(stats: dict, digits: int = 2) -> str:
    """Format a :func:`summary` as ``median [min-max]``."""
    return (f'{stats["median"]:.{digits}f} [{stats["min"]:.{digits}f}-'
            f'{stats["max"]:.{digits}f}]')


BASE = 'cv2.VideoCapture (in-process)'
CONTAINED = 'VideoFileSource pyav (child)'


def bare_table(passes: dict[str, list[dict]]) -> dict[str, dict]:
    """
    Print the bare read loop's table; return its numbers.

    Returns
    -------
    dict
        Per way: per-frame and per-pass summaries and their ratios to the
        baseline, taken within each round.

    """
    results = {}
    base = passes[BASE]
    for name, runs in passes.items():
        steady = [p['steady_s'] / (p['frames'] - 1) * 1000.0 for p in runs]
        cpu = [(p['cpu_s'] - p['startup_cpu_s']) / p['frames'] * 1000.0 for p in runs]
        base_steady = [p['steady_s'] / (p['frames'] - 1) * 1000.0 for p in base]
        base_cpu = [p['cpu_s'] / p['frames'] * 1000.0 for p in base]
        results[name] = {
            'frames': runs[0]['frames'],
            'wall_ms_per_frame': summary(steady),
            'wall_ratio': summary([a / b for a, b in zip(steady, base_steady)]),
            'cpu_ms_per_frame': summary(cpu),
            'cpu_ratio': summary([a / b for a, b in zip(cpu, base_cpu)]),
            'pass_s': summary([p['pass_s'] for p in runs]),
            'pass_ratio': summary([p['pass_s'] / b['pass_s'] for p, b in zip(runs, base)]),
            'startup_cpu_s': summary([p['startup_cpu_s'] for p in runs]),
        }
        frame, reference = runs[0]['frame10'], base[0]['frame10']
        diff = np.abs(frame.astype(np.int16) - reference.astype(np.int16))
        results[name]['frame10_vs_baseline'] = {'max': int(diff.max()),
                                                'mean': float(diff.mean())}
    print(f'{"way":31s} {"wall ms/f":>18s} {"ratio":>16s} {"CPU ms/f":>18s} '
          f'{"ratio":>16s} {"pass s":>16s} {"ratio":>16s} {"start-up CPU s":>16s} '
          f'{"frame 10 vs base":>16s}')
    for name, r in results.items():
        check = r['frame10_vs_baseline']
        same = f'max {check["max"]} mean {check["mean"]:.2f}'
        print(f'{name:31s} {spread(r["wall_ms_per_frame"]):>18s} '
              f'{spread(r["wall_ratio"]):>16s} {spread(r["cpu_ms_per_frame"]):>18s} '
              f'{spread(r["cpu_ratio"]):>16s} {spread(r["pass_s"]):>16s} '
              f'{spread(r["pass_ratio"]):>16s} {spread(r["startup_cpu_s"]):>16s} '
              f'{same:>16s}')
    for what, way, key in (('steady state, wall per frame', CONTAINED, 'wall_ratio'),
                           ('steady state, CPU per frame', CONTAINED, 'cpu_ratio'),
                           ('whole pass with start-up, wall', CONTAINED, 'pass_ratio'),
                           ('whole pass, child started ahead (estimate), wall', AHEAD,
                            'pass_ratio')):
        stats = results[way][key]
        verdict = 'met' if stats['median'] <= TARGET_RATIO else 'not met'
        if stats['median'] <= TARGET_RATIO < stats['max']:
            verdict += ' (median; not in every round)'
        print(f'target <= {TARGET_RATIO}x cv2.VideoCapture, {what}: {spread(stats)}x, '
              f'{verdict}')
    return results


def work_table(passes: dict[str, list[dict]]) -> dict[str, dict]:
    """Print the table with per-frame work (steady-state wall); return its numbers."""
    results = {}
    base = [p['steady_s'] / (p['frames'] - 1) * 1000.0 for p in passes[BASE]]
    print(f'{"way":31s} {"wall ms/f":>18s} {"ratio":>16s}')
    for name, runs in passes.items():
        steady = [p['steady_s'] / (p['frames'] - 1) * 1000.0 for p in runs]
        results[name] = {'wall_ms_per_frame': summary(steady),
                         'wall_ratio': summary([a / b for a, b in zip(steady, base)])}
        print(f'{name:31s} {spread(results[name]["wall_ms_per_frame"]):>18s} '
              f'{spread(results[name]["wall_ratio"]):>16s}')
    return results


def main(argv: list[str] | None = None) -> int:
    """
    Run the benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=600, help='clip length (default 600)')
    parser.add_argument('--repeats', type=int, default=9,
                        help='rounds of the bare read loop (default 9)')
    parser.add_argument('--work-ms', type=float, default=5.0,
                        help='per-frame work of the second table, ms (default 5; 0: none)')
    parser.add_argument('--work-repeats', type=int, default=3,
                        help='rounds of the second table (default 3)')
    parser.add_argument('--json', metavar='OUT.json', help='write the results')
    args = parser.parse_args(argv)
    # One thread for OpenCV's own functions: the comparison is of decoders, not
    # of thread pools.
    cv2.setNumThreads(1)
    OVERLAP_S[0] = pipeline_build_s()
    with tempfile.TemporaryDirectory() as folder:
        clip = Path(folder) / 'clip.mp4'
        codec = write_clip(clip, args.frames)
        bare = run_rounds(clip, args.repeats)
        worked = {}
        if args.work_ms > 0 and args.work_repeats > 0:
            worked = run_rounds(clip, args.work_repeats, make_work(args.work_ms))
    print(f'decode: {args.frames} frames {WIDTH}x{HEIGHT} {codec}; bare read loop, '
          f'{args.repeats} rounds, median [lowest-highest]; ratios to cv2.VideoCapture '
          f'within each round; estimate builds its pipeline in {OVERLAP_S[0]:.2f} s while '
          f'its decoder child starts (the "ahead" way)')
    results = bare_table(bare)
    with_work = {}
    if worked:
        print(f'\nwith {args.work_ms:g} ms of work per frame: steady-state wall, '
              f'{args.work_repeats} rounds')
        with_work = work_table(worked)
    if args.json:
        Path(args.json).write_text(json.dumps({'codec': codec, 'frames': args.frames,
                                               'pipeline_build_s': OVERLAP_S[0],
                                               'repeats': args.repeats, 'results': results,
                                               'work_ms': args.work_ms,
                                               'with_work': with_work}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
