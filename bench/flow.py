#!/usr/bin/env python3
"""
Benchmark of the motion core: flow methods, the Jacobi sweep, segmentation.

Not a test. Prints a table (ms/frame per method and size, ms per Jacobi
iteration, blocked as the flow runs it and one pass per sweep, against the
memory floor of one pass per sweep; segmentation + blobs; endpoint errors on
the synthetic cases) and writes JSON with --json. Single-threaded by default
(numba and OpenCV threads set to 1) for the one-core targets;
``--hs-threads 1,2`` times the Horn-Schunck variants at each of those values
of their ``threads`` option in the same run (the numba pool is then sized to
the largest).
"""

import argparse
import json
import os
import sys
import time

# Thread counts must be fixed before numba and OpenCV start their pools; the
# pool must hold the largest --hs-threads value (numba.set_num_threads caps).
_THREADS = '1'
if '--threads' in sys.argv:
    _THREADS = sys.argv[sys.argv.index('--threads') + 1]
_POOL = _THREADS
if '--hs-threads' in sys.argv:
    _VALUES = sys.argv[sys.argv.index('--hs-threads') + 1].split(',')
    if all(value.strip().isdigit() and int(value) > 0 for value in _VALUES):
        _POOL = str(max([int(_THREADS)] + [int(value) for value in _VALUES]))
os.environ.setdefault('NUMBA_NUM_THREADS', _POOL)

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from vspeed_ros.core.flow import make_flow_estimator  # noqa: E402
from vspeed_ros.core.flow.horn_schunck import numba_threads  # noqa: E402
from vspeed_ros.core.flow.hs_kernels import (hs_coefficients, hs_jacobi,  # noqa: E402
                                             hs_jacobi_parallel)
from vspeed_ros.core.flow.synthetic import (endpoint_error, shifted_pair,  # noqa: E402
                                            side_by_side_pair, vehicle_pair)
from vspeed_ros.core.intake.allocator import keep_freed_memory  # noqa: E402
from vspeed_ros.core.motion.blobs import find_blobs  # noqa: E402
from vspeed_ros.core.motion.segmentation import MotionSegmenter  # noqa: E402

SIZES = ((160, 120), (320, 240), (640, 480), (1280, 720))
VARIANTS = (
    ('hs', 'hs', {}),
    ('hs_pyramid', 'hs_pyramid', {}),
    ('hs_pyramid quality', 'hs_pyramid', {'warps': 2, 'median': 5, 'iterations': 20}),
    ('hs_pyramid edges', 'hs_pyramid', {'edge_sigma': 0.05}),
    ('hs_pyramid fine', 'hs_pyramid', {'fine_alpha': 0.02}),
    ('lk', 'lk', {}),
    ('lk_pyramid', 'lk_pyramid', {}),
    ('farneback', 'farneback', {}),
    ('dis medium', 'dis', {}),
    ('dis ultrafast', 'dis', {'preset': 'ultrafast'}),
)
#: Methods that take the ``threads`` option (--hs-threads).
THREADED_METHODS = ('hs', 'hs_pyramid')
SHIFTS = ((0.5, 0.0), (2.0, 0.0), (1.3, -0.7))
# Bytes one Jacobi sweep touches per pixel when it is a pass over the image:
# reads ax, ay, at, u, v and writes u, v, float32 each (neighbours come from
# cache). The blocked kernel makes one pass per BLOCK_SWEEPS sweeps, so it can
# beat this floor.
JACOBI_BYTES_PER_PIXEL = 7 * 4


def log(message: str) -> None:
    """
    Print progress on stderr.

    Parameters
    ----------
    message : str
        Text to print.

    """
    print(message, file=sys.stderr, flush=True)


def timed(function, repeats: int) -> float:
    """
    Return the best wall time of a call in ms, after one warm-up call.

    The best of several calls, not the median: on a shared machine the
    other processes only ever add time.

    Parameters
    ----------
    function : callable
        Called without arguments.
    repeats : int
        Number of timed calls.

    Returns
    -------
    float
        Best time in milliseconds.

    """
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return 1000.0 * min(times)


def copy_bandwidth(megabytes: int = 128) -> float:
    """
    Measure the memory-copy bandwidth (bytes read + written per second).

    Parameters
    ----------
    megabytes : int
        Buffer size, well beyond the caches.

    Returns
    -------
    float
        Bandwidth in GB/s.

    """
    source = np.ones(megabytes * 2 ** 20 // 4, np.float32)
    target = np.empty_like(source)
    best = min(timed(lambda: np.copyto(target, source), 1) for _ in range(7))
    return 2 * source.nbytes / (best / 1000.0) / 1e9


def jacobi_ms(width: int, height: int, iterations: int = 50,
              blocked: bool = True) -> float:
    """
    Return the time of one Jacobi sweep in ms.

    Parameters
    ----------
    width, height : int
        Image size.
    iterations : int
        Sweeps per timed call.
    blocked : bool
        The serial kernel, ``BLOCK_SWEEPS`` sweeps per pass over the image
        (what the flow runs); False: one pass per sweep (the row-parallel
        kernel on one thread), the memory floor's model.

    Returns
    -------
    float
        Milliseconds per sweep.

    """
    rng = np.random.default_rng(0)
    e1 = rng.random((height, width), dtype=np.float32)
    e2 = rng.random((height, width), dtype=np.float32)
    zero = np.zeros_like(e1)
    ax, ay, at = (np.empty_like(e1) for _ in range(3))
    hs_coefficients(e1, e2, zero, zero, 1e-3, False, ax, ay, at)
    buffers = [np.zeros_like(e1) for _ in range(4)]
    if blocked:
        return timed(lambda: hs_jacobi(ax, ay, at, *buffers, iterations), 5) / iterations
    with numba_threads(1):
        return timed(lambda: hs_jacobi_parallel(ax, ay, at, *buffers, iterations),
                     5) / iterations


def segmentation_ms(width: int, height: int) -> float:
    """
    Return the time of threshold + median + morphology + blobs in ms.

    Parameters
    ----------
    width, height : int
        Image size.

    Returns
    -------
    float
        Milliseconds per frame.

    """
    prev, next_, _ = vehicle_pair((height, width), box=(
        width // 4, height * 3 // 8, width * 3 // 10, height // 4), seed=3)
    flow = make_flow_estimator('hs_pyramid').compute(prev, next_)
    segmenter = MotionSegmenter()
    return timed(lambda: find_blobs(segmenter.segment(flow), flow, min_area=50), 30)


def accuracy(width: int, height: int, variants=VARIANTS) -> dict:
    """
    Return the mean endpoint errors of every variant on the synthetic cases.

    Parameters
    ----------
    width, height : int
        Size of the synthetic frames.
    variants : sequence of tuple
        ``(label, method, options)`` rows of ``VARIANTS`` to run.

    Returns
    -------
    dict
        variant -> case -> endpoint error in px.

    """
    shape = (height, width)
    cases = {}
    for shift in SHIFTS:
        prev, next_ = shifted_pair(shape, shift, seed=1)
        truth = np.zeros(shape + (2,), np.float32)
        truth[..., 0], truth[..., 1] = shift
        cases[f'shift {shift[0]:g},{shift[1]:g}'] = (prev, next_, truth, None)
    box = (width // 4, height * 3 // 8, width * 3 // 10, height // 4)
    prev, next_, truth = vehicle_pair(shape, box=box, speed=4)
    cases['vehicle 4px'] = (prev, next_, truth, truth[..., 0] > 0)
    cases['road around it'] = (prev, next_, truth, truth[..., 0] == 0)
    # Two vehicles side by side at 4 and 6 px/frame: error within 3 px of the
    # row where their flows meet (the highway overtaking pair).
    size = (width * 2 // 5, height // 6)
    top = height // 4
    prev, next_, truth = side_by_side_pair(shape, x0=width // 5, y0=top, size=size)
    band = np.zeros(shape, bool)
    band[top + size[1] - 3:top + size[1] + 3, width // 5:width // 5 + size[0]] = True
    cases['side-by-side'] = (prev, next_, truth, band)
    result = {}
    for label, method, options in variants:
        estimator = make_flow_estimator(method, **options)
        errors = {}
        for case, (first, second, truth, where) in cases.items():
            estimator.reset()
            errors[case] = endpoint_error(estimator.compute(first, second), truth, where)
        result[label] = errors
        log(f'[accuracy] {label}: ' + ', '.join(f'{v:.3f}' for v in errors.values()))
    return result


def speed(sizes, repeats: int, variants=VARIANTS) -> dict:
    """
    Return ms/frame of every variant at every size.

    Parameters
    ----------
    sizes : sequence of tuple
        ``(W, H)`` sizes.
    repeats : int
        Timed calls per measurement.
    variants : sequence of tuple
        ``(label, method, options)`` rows of ``VARIANTS`` to run.

    Returns
    -------
    dict
        variant -> ``'WxH'`` -> ms/frame.

    """
    result = {label: {} for label, _, _ in variants}
    for width, height in sizes:
        prev, next_, _ = vehicle_pair((height, width), box=(
            width // 4, height * 3 // 8, width * 3 // 10, height // 4))
        frames = [np.round(f * 255).astype(np.uint8) for f in (prev, next_)]
        for label, method, options in variants:
            estimator = make_flow_estimator(method, **options)
            result[label][f'{width}x{height}'] = timed(
                lambda est=estimator: est.compute(*frames), repeats)
        log(f'[speed] {width}x{height} done')
    return result


def main(argv: list[str] | None = None) -> int:
    """
    Run the benchmark.

    Parameters
    ----------
    argv : list of str or None
        Command-line arguments (default: sys.argv).

    Returns
    -------
    int
        Exit status.

    """
    parser = argparse.ArgumentParser(
        description='Benchmark the motion core (flow, Jacobi sweep, segmentation).')
    parser.add_argument('--json', metavar='PATH', help='also write the results as JSON')
    parser.add_argument('--threads', default=_THREADS,
                        help='numba and OpenCV threads (default 1: the one-core figures)')
    parser.add_argument('--repeats', type=int, default=7, help='timed calls per figure')
    parser.add_argument('--accuracy-size', default='640x480', metavar='WxH',
                        help='size of the synthetic accuracy cases (default 640x480)')
    parser.add_argument('--quick', action='store_true', help='only 160x120 and 320x240')
    parser.add_argument('--only', metavar='LABEL[,LABEL...]',
                        help='run only these variants (labels of the table, e.g. '
                        '"hs_pyramid,hs_pyramid edges")')
    parser.add_argument('--sizes', metavar='WxH[,WxH...]',
                        help='frame sizes to time (default 160x120 ... 1280x720)')
    parser.add_argument('--hs-threads', metavar='N[,N...]',
                        help='time the hs / hs_pyramid variants at each of these values of '
                        'their threads option (rows "<label> t<N>"; default: option unset, 1)')
    args = parser.parse_args(argv)
    variants = VARIANTS
    if args.only:
        wanted = [label.strip() for label in args.only.split(',')]
        unknown = sorted(set(wanted) - {label for label, _, _ in VARIANTS})
        if unknown:
            print(f'bench/flow.py: --only: unknown variant(s) {unknown}', file=sys.stderr)
            return 2
        variants = tuple(row for row in VARIANTS if row[0] in wanted)
    if args.hs_threads:
        try:
            counts = [int(n) for n in args.hs_threads.split(',')]
        except ValueError:
            counts = []
        if not counts or min(counts) < 1:
            print(f'bench/flow.py: --hs-threads {args.hs_threads!r}: expected positive '
                  'integers N[,N...]', file=sys.stderr)
            return 2
        variants = tuple(
            (f'{label} t{n}', method, dict(options, threads=n)) if method in THREADED_METHODS
            else (label, method, options)
            for label, method, options in variants
            for n in (counts if method in THREADED_METHODS else counts[:1]))
    try:
        acc_w, acc_h = (int(n) for n in args.accuracy_size.lower().split('x'))
    except ValueError:
        print(f'bench/flow.py: --accuracy-size {args.accuracy_size!r}: expected WxH',
              file=sys.stderr)
        return 2
    cv2.setNumThreads(int(args.threads))
    sizes = SIZES[:2] if args.quick else SIZES
    if args.sizes:
        try:
            sizes = tuple(tuple(int(n) for n in size.lower().split('x'))
                          for size in args.sizes.split(','))
        except ValueError:
            print(f'bench/flow.py: --sizes {args.sizes!r}: expected WxH[,WxH...]',
                  file=sys.stderr)
            return 2
    # As the nodes and estimate do; VSPEED_MALLOC=system measures glibc's default.
    kept = keep_freed_memory()
    log(f"[bench] allocator: {'freed memory kept' if kept else 'the C library policy'}")
    log('[bench] memory-copy bandwidth')
    bandwidth = copy_bandwidth()
    jacobi = {}
    for width, height in sizes:
        measured = jacobi_ms(width, height)
        plain = jacobi_ms(width, height, blocked=False)
        floor = width * height * JACOBI_BYTES_PER_PIXEL / (bandwidth * 1e9) * 1000.0
        jacobi[f'{width}x{height}'] = {'ms': measured, 'plain_ms': plain, 'floor_ms': floor,
                                       'ratio': measured / floor}
    log('[bench] segmentation + blobs')
    segmentation = {f'{w}x{h}': segmentation_ms(w, h) for w, h in sizes}
    log('[bench] flow methods')
    flow = speed(sizes, args.repeats, variants)
    log(f'[bench] accuracy at {acc_w}x{acc_h}')
    errors = accuracy(acc_w, acc_h, variants)
    report = {'threads': int(args.threads), 'freed_memory_kept': kept,
              'copy_bandwidth_gbps': bandwidth,
              'jacobi_bytes_per_pixel': JACOBI_BYTES_PER_PIXEL, 'jacobi': jacobi,
              'segmentation_ms': segmentation, 'flow_ms': flow,
              'accuracy_size': f'{acc_w}x{acc_h}', 'endpoint_error_px': errors,
              'hs_pyramid_options': make_flow_estimator('hs_pyramid').options}
    print_table(report, sizes)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(report, stream, indent=2)
    return 0


def print_table(report: dict, sizes) -> None:
    """
    Print the results as plain-text tables on stdout.

    Parameters
    ----------
    report : dict
        The results of :func:`main`.
    sizes : sequence of tuple
        ``(W, H)`` sizes measured.

    """
    keys = [f'{w}x{h}' for w, h in sizes]
    allocator = 'freed memory kept' if report['freed_memory_kept'] else 'C library policy'
    print(f"threads: {report['threads']}, allocator: {allocator}, memory-copy bandwidth "
          f"{report['copy_bandwidth_gbps']:.1f} GB/s (read + write)")
    print(f"\n{'ms/frame (best of N)':<20}" + ''.join(f'{k:>12}' for k in keys))
    for label, row in report['flow_ms'].items():
        print(f'{label:<20}' + ''.join(f'{row[k]:>12.2f}' for k in keys))
    print(f"{'segment + blobs':<20}" + ''.join(
        f"{report['segmentation_ms'][k]:>12.2f}" for k in keys))
    print(f"\n{'Jacobi sweep':<20}" + ''.join(
        f'{k:>12}' for k in keys) + f"  ({report['jacobi_bytes_per_pixel']} B/px)")
    for field, name in (('ms', 'ms/iteration'), ('plain_ms', 'one pass per sweep'),
                        ('floor_ms', 'memory floor ms'), ('ratio', 'ratio to floor')):
        print(f'{name:<20}' + ''.join(f"{report['jacobi'][k][field]:>12.3f}" for k in keys))
    cases = list(next(iter(report['endpoint_error_px'].values())))
    print(f"\nendpoint error px at {report['accuracy_size']}")
    print(f"{'':<20}" + ''.join(f'{c:>16}' for c in cases))
    for label, row in report['endpoint_error_px'].items():
        print(f'{label:<20}' + ''.join(f'{row[c]:>16.3f}' for c in cases))


if __name__ == '__main__':
    sys.exit(main())
