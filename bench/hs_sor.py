#!/usr/bin/env python3
"""
Benchmark: red-black SOR against the cache-blocked Jacobi sweep, same run, same frames.

Not a test. On a textured pair moved by a known sub-pixel shift it computes
the Horn-Schunck coefficients once, then times (best of ``--repeat``) the
finest-level solvers from a zero start: Jacobi (``hs_jacobi``, the default
solver) and red-black SOR (``hs_sor``) for several iteration counts, with
the distance of each result to the converged solution (SOR run to
``--reference`` iterations) and its endpoint error against the true shift.
Prints the time per iteration of each and, for each SOR row, the ratio of
the time Jacobi needs to get as close to the solution to the time SOR took.
Only ratios measured in one run mean anything on a shared machine.
"""

import argparse
import os
import sys
import time

os.environ.setdefault('NUMBA_NUM_THREADS', '1')

import numpy as np  # noqa: E402

from vspeed_ros.core.flow.hs_kernels import hs_coefficients, hs_jacobi, hs_sor  # noqa: E402
from vspeed_ros.core.flow.synthetic import shifted_pair  # noqa: E402

SHIFT = (0.6, -0.3)


def parse_size(text: str) -> tuple[int, int]:
    """
    Parse ``WxH``.

    Parameters
    ----------
    text : str
        E.g. ``1280x720``.

    Returns
    -------
    tuple of int
        ``(height, width)``.

    Raises
    ------
    argparse.ArgumentTypeError
        Naming the bad value.

    """
    try:
        width, height = (int(part) for part in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'--size {text!r}: expected WxH, e.g. 1280x720')
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f'--size {text!r}: at least 16x16')
    return height, width


def best_time(run, repeat: int) -> float:
    """
    Return the fastest of ``repeat`` runs, in seconds.

    Parameters
    ----------
    run : callable
        What to time.
    repeat : int
        Runs.

    Returns
    -------
    float
        Seconds.

    """
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    """
    Run the benchmark and print its table.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--size', type=parse_size, default=(720, 1280), help='WxH (1280x720)')
    parser.add_argument('--alpha', type=float, default=0.04, help='smoothness weight')
    parser.add_argument('--omega', type=float, default=1.5, help='SOR relaxation (1.5)')
    parser.add_argument('--repeat', type=int, default=3, help='timed runs, best kept (3)')
    parser.add_argument('--reference', type=int, default=300,
                        help='SOR iterations of the converged solution (300)')
    options = parser.parse_args(argv)
    if not 0.0 < options.omega < 2.0:
        parser.error(f'--omega {options.omega}: must be in (0, 2)')
    e1, e2 = shifted_pair(options.size, SHIFT)
    ax, ay, at = (np.empty_like(e1) for _ in range(3))
    zero = np.zeros_like(e1)
    hs_coefficients(e1, e2, zero, zero, options.alpha ** 2, False, ax, ay, at)
    scratch = (np.empty_like(e1), np.empty_like(e1))
    print(f'{options.size[1]}x{options.size[0]}: converged solution '
          f'({options.reference} SOR iterations)...', file=sys.stderr)
    ref_u, ref_v = hs_sor(ax, ay, at, zero.copy(), zero.copy(), options.reference,
                          options.omega)
    inner = (slice(16, -16), slice(16, -16))

    def measure(solver: str, iterations: int) -> tuple[float, float, float]:
        if solver == 'jacobi':
            def run():
                return hs_jacobi(ax, ay, at, zero.copy(), zero.copy(), *scratch, iterations)
        else:
            def run():
                return hs_sor(ax, ay, at, zero.copy(), zero.copy(), iterations, options.omega)
        u, v = run()
        distance = float(np.hypot(u - ref_u, v - ref_v)[inner].mean())
        epe = float(np.hypot(u - SHIFT[0], v - SHIFT[1])[inner].mean())
        return best_time(run, options.repeat), distance, epe

    rows = [('jacobi', n) + measure('jacobi', n) for n in (10, 20, 50, 100)]
    rows += [('sor', n) + measure('sor', n) for n in (2, 5, 10, 20)]
    per_jacobi = (rows[3][2] - rows[0][2]) / 90
    print(f'{"solver":>7} {"iter":>5} {"ms":>8} {"to solution px":>15} {"EPE px":>8} '
          f'{"Jacobi time for as close / this":>32}')
    for solver, n, seconds, distance, epe in rows:
        ratio = ''
        if solver == 'sor':
            # Jacobi's time to get as close: the first Jacobi row at least as close,
            # else more than the longest Jacobi run.
            closer = [r for r in rows if r[0] == 'jacobi' and r[3] <= distance]
            ratio = (f'{closer[0][2] / seconds:.2f} (Jacobi {closer[0][1]} it)' if closer
                     else f'> {rows[3][2] / seconds:.2f}')
        print(f'{solver:>7} {n:>5} {1e3 * seconds:>8.1f} {distance:>15.2e} {epe:>8.4f} '
              f'{ratio:>32}')
    per_sor = (rows[-1][2] - rows[4][2]) / 18
    print(f'time per iteration: SOR / Jacobi = {per_sor / per_jacobi:.2f} '
          f'(Jacobi {1e3 * per_jacobi:.2f} ms, SOR {1e3 * per_sor:.2f} ms)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
