#!/usr/bin/env python3
"""
Benchmark of video decoding: the contained decoder against ``cv2.VideoCapture``.

Not a test. Writes a 640x480 H.264 clip (PyAV's libx264, or mpeg4 when this
PyAV has no H.264 encoder: the table says which) of textured moving content
into a temporary folder, then decodes it to BGR frames, in the same run and
interleaved (``--repeats`` rounds, medians reported):

- ``cv2.VideoCapture`` in this process (the baseline);
- :class:`vspeed_ros.core.intake.sources.VideoFileSource` with ``decoder='pyav'``
  (PyAV in a child process, frames over shared memory and lent to the
  reader as views of their ring slot: what estimate and intake_node use);
- the same with ``decoder='opencv'``;
- PyAV in this process (what the child does, without the hand-over).

Per way: wall ms/frame after the first frame, the wall time of the whole
pass with its start-up (the child process is a fresh Python interpreter
importing numpy and PyAV), and the CPU time of the pass (this process's
threads plus the decoder child's, from ``getrusage``), with the CPU time of
a child that starts, probes the file and stops counted apart
("start-up CPU") so that the per-frame CPU cost is the decoding and the
hand-over. CPU time is the cost that load on a shared machine disturbs
least; wall times there are noisy. Prints a table and the ratios to the
baseline; ``--json`` writes them.

A second table times the same ways with a consumer that works on each frame
(``--work-ms``, about that many ms of OpenCV filtering per frame, as the
pipeline's flow step would): in-process decoding adds its time to the work,
while the child decodes the next frames during it.
"""

import argparse
from fractions import Fraction
import json
from pathlib import Path
import resource
import statistics
import sys
import tempfile
import time
from typing import Callable, Iterator

import av
import cv2
import numpy as np

from vspeed_ros.core.intake.sources import VideoFileSource

WIDTH, HEIGHT, FPS = 640, 480, 25
#: The issue's cost target: the contained decoder at most this times cv2.VideoCapture.
TARGET_RATIO = 1.2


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
    """Yield the BGR frames of PyAV in this process (threads as in the child)."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = 'AUTO'
        for frame in container.decode(stream):
            yield frame.to_ndarray(format='bgr24')


def source_frames(decoder: str) -> Callable[[Path], Iterator[np.ndarray]]:
    """Return a reader through VideoFileSource with ``decoder``."""
    def frames(path: Path) -> Iterator[np.ndarray]:
        for frame in VideoFileSource(path, decoder=decoder):
            yield frame.image
    return frames


WAYS = {
    'cv2.VideoCapture (in-process)': opencv_frames,
    'VideoFileSource pyav (child)': source_frames('pyav'),
    'VideoFileSource opencv (child)': source_frames('opencv'),
    'PyAV in-process': pyav_frames,
}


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
              work: Callable[[np.ndarray], None] | None = None) -> tuple:
    """
    Decode the clip once.

    Returns
    -------
    tuple
        ``(frames, total s, s after the first frame, checksum of frame 10,
        CPU s)``.

    """
    cpu0 = cpu_seconds()
    start = time.perf_counter()
    first = None
    count, check = 0, 0
    for image in reader(path):
        if first is None:
            first = time.perf_counter()
        if count == 10:
            check = int(image.astype(np.int64).sum())
        if work is not None:
            work(image)
        count += 1
    end = time.perf_counter()
    return count, end - start, end - first, check, cpu_seconds() - cpu0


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
    parser.add_argument('--frames', type=int, default=300, help='clip length (default 300)')
    parser.add_argument('--repeats', type=int, default=5,
                        help='interleaved rounds; medians reported (default 5)')
    parser.add_argument('--work-ms', type=float, default=10.0,
                        help='per-frame work of the second table, ms (default 10; 0: none)')
    parser.add_argument('--json', metavar='OUT.json', help='write the results')
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as folder:
        clip = Path(folder) / 'clip.mp4'
        codec = write_clip(clip, args.frames)
        runs: dict[str, list[tuple]] = {name: [] for name in WAYS}
        worked: dict[str, list[tuple]] = {name: [] for name in WAYS}
        startups: dict[str, list[float]] = {'pyav': [], 'opencv': []}
        work = make_work(args.work_ms) if args.work_ms > 0 else None
        for _ in range(args.repeats):
            for name, reader in WAYS.items():
                runs[name].append(time_pass(reader, clip))
            for decoder, values in startups.items():
                values.append(startup_cpu(clip, decoder))
            if work is not None:
                for name, reader in WAYS.items():
                    worked[name].append(time_pass(reader, clip, work))
    base = 'cv2.VideoCapture (in-process)'
    results = {}
    for name, passes in runs.items():
        count = passes[0][0]
        steady = statistics.median(p[2] for p in passes) / max(count - 1, 1) * 1000.0
        total = statistics.median(p[1] for p in passes)
        startup = 0.0
        for decoder in startups:
            if f'VideoFileSource {decoder}' in name:
                startup = statistics.median(startups[decoder])
        cpu = statistics.median(p[4] for p in passes)
        results[name] = {'frames': count, 'ms_per_frame': steady, 'total_s': total,
                         'cpu_s': cpu, 'startup_cpu_s': startup,
                         'cpu_ms_per_frame': (cpu - startup) / count * 1000.0,
                         'checksum_frame10': passes[0][3]}
    print(f'decode: {args.frames} frames {WIDTH}x{HEIGHT} {codec}, median of '
          f'{args.repeats} interleaved rounds')
    print(f'{"way":31s} {"frames":>6s} {"wall ms/f":>9s} {"ratio":>5s} {"pass s":>6s} '
          f'{"ratio":>5s} {"start-up CPU s":>14s} {"CPU ms/f":>8s} {"ratio":>5s}')
    for name, r in results.items():
        r['ratio_ms_per_frame'] = r['ms_per_frame'] / results[base]['ms_per_frame']
        r['ratio_total'] = r['total_s'] / results[base]['total_s']
        r['ratio_cpu_per_frame'] = r['cpu_ms_per_frame'] / results[base]['cpu_ms_per_frame']
        print(f'{name:31s} {r["frames"]:6d} {r["ms_per_frame"]:9.2f} '
              f'{r["ratio_ms_per_frame"]:5.2f} {r["total_s"]:6.2f} {r["ratio_total"]:5.2f} '
              f'{r["startup_cpu_s"]:14.2f} {r["cpu_ms_per_frame"]:8.2f} '
              f'{r["ratio_cpu_per_frame"]:5.2f}')
    checks = {r['checksum_frame10'] for r in results.values()}
    print(f'frame 10 identical in every way: {len(checks) == 1}')
    contained = results['VideoFileSource pyav (child)']
    for what, key in (('wall per frame', 'ratio_ms_per_frame'),
                      ('CPU per frame', 'ratio_cpu_per_frame'),
                      ('whole pass with start-up', 'ratio_total')):
        verdict = 'met' if contained[key] <= TARGET_RATIO else 'not met'
        print(f'target <= {TARGET_RATIO}x cv2.VideoCapture, {what}: {contained[key]:.2f}x, '
              f'{verdict}')
    with_work = {}
    if work is not None:
        print(f'\nwith {args.work_ms:g} ms of work per frame (wall, after the first frame)')
        print(f'{"way":31s} {"ms/frame":>9s} {"ratio":>5s}')
        base_ms = statistics.median(p[2] for p in worked[base]) / (args.frames - 1) * 1000
        for name, passes in worked.items():
            ms = statistics.median(p[2] for p in passes) / (passes[0][0] - 1) * 1000.0
            with_work[name] = {'ms_per_frame': ms, 'ratio': ms / base_ms}
            print(f'{name:31s} {ms:9.2f} {ms / base_ms:5.2f}')
    if args.json:
        Path(args.json).write_text(json.dumps({'codec': codec, 'frames': args.frames,
                                               'results': results, 'work_ms': args.work_ms,
                                               'with_work': with_work}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
