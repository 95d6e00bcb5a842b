"""
Horn-Schunck optical flow: the classic single-scale form and the pyramid.

The classic form is the dissertation's chapter 3.5 to the letter: derivatives
over the 2x2x2 cube of the two frames, the weighted neighbour average and the
Jacobi iteration (eq. 3.8)

    u = ubar - Ix (Ix ubar + Iy vbar + It) / (alpha^2 + Ix^2 + Iy^2)
    v = vbar - Iy (Ix ubar + Iy vbar + It) / (alpha^2 + Ix^2 + Iy^2)

It underestimates any motion over about 1 px, so the pyramid form runs the
same iteration coarse to fine, warping the second frame by the current flow
(bicubic) at each level and solving for the total flow there.
"""

from contextlib import contextmanager, nullcontext
from typing import Iterator

import cv2
import numba
import numpy as np

from vspeed_ros.core.flow.base import FlowEstimator, Option
from vspeed_ros.core.flow.hs_edge_kernels import (edge_weights, hs_coefficients_weighted,
                                                  hs_jacobi_weighted)
from vspeed_ros.core.flow.hs_edge_kernels import (hs_coefficients_weighted_parallel,
                                                  hs_jacobi_weighted_parallel)
from vspeed_ros.core.flow.hs_kernels import (hs_coefficients, hs_coefficients_parallel,
                                             hs_jacobi, hs_jacobi_parallel, hs_sor)
from vspeed_ros.core.flow.pyramid import (build_pyramid, resize_flow, resize_flow_field,
                                          warp_image)


#: Levels with fewer pixels run the serial kernels whatever ``threads`` says:
#: there a parallel region's launch costs more than the split saves.
PARALLEL_MIN_PIXELS = 64 * 64

#: The ``threads`` option, shared by ``hs`` and ``hs_pyramid``.
THREADS_OPTION = Option(1, int, low=0, high=256,
                        doc='numba threads of the Jacobi and coefficient kernels, rows split '
                        'over them (1: the serial kernels, 0: all cores)')


def kernel_threads(threads: int) -> int:
    """
    Return the number of numba threads a ``threads`` option asks for.

    Parameters
    ----------
    threads : int
        The option: 1 serial, 0 all of numba's threads, n at most n.

    Returns
    -------
    int
        Between 1 and ``numba.config.NUMBA_NUM_THREADS`` (the pool's size,
        all cores unless the environment variable ``NUMBA_NUM_THREADS``
        limits it).

    """
    pool = numba.config.NUMBA_NUM_THREADS
    return pool if threads == 0 else min(threads, pool)


@contextmanager
def numba_threads(count: int) -> Iterator[None]:
    """
    Run the body with ``count`` numba threads, then restore the previous count.

    numba's thread count is per calling thread, so this changes it for the
    body only.

    Parameters
    ----------
    count : int
        Threads, at most ``numba.config.NUMBA_NUM_THREADS``.

    Yields
    ------
    None
        Control, with the count set.

    """
    previous = numba.get_num_threads()
    numba.set_num_threads(count)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def _level_buffers(shape: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """Return the coefficient planes ``ax, ay, at`` and two scratch flow planes."""
    return tuple(np.empty(shape, np.float32) for _ in range(5))


def _serial(threads: int, size: int) -> bool:
    """Tell whether a level of ``size`` pixels runs the serial kernels."""
    return threads == 1 or size < PARALLEL_MIN_PIXELS


def _solve_level(e1: np.ndarray, e2: np.ndarray, u: np.ndarray, v: np.ndarray,
                 alpha: float, iterations: int, linearise: bool, threads: int = 1,
                 omega: float = 0.0,
                 weights: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """
    Run the Horn-Schunck iteration on one pair, starting from ``u, v``.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        ``(H, W)`` float32 frames (``e2`` warped by ``u, v`` if linearise).
    u, v : numpy.ndarray
        ``(H, W)`` float32 starting flow (overwritten).
    alpha : float
        Smoothness weight.
    iterations : int
        Jacobi sweeps.
    linearise : bool
        Solve for the total flow about ``u, v`` (warped frames); the
        edge-aware term always does.
    threads : int
        Numba threads from :func:`kernel_threads` (1: serial kernels).
    omega : float
        0: Jacobi sweeps (:func:`hs_jacobi`); else red-black SOR sweeps with
        this relaxation factor (:func:`hs_sor`, serial whatever ``threads``;
        Jacobi always with ``weights``).
    weights : tuple of numpy.ndarray, optional
        ``(g, W_p)`` of :func:`hs_edge_kernels.edge_weights` for ``e1``: the
        edge-aware smoothness term; None: the plain eq. 3.8.

    Returns
    -------
    tuple of numpy.ndarray
        The flow after the iterations.

    """
    ax, ay, at, scratch_u, scratch_v = _level_buffers(e1.shape)
    serial = _serial(threads, e1.size)
    with nullcontext() if serial else numba_threads(threads):
        if weights is None:
            (hs_coefficients if serial else hs_coefficients_parallel)(
                e1, e2, u, v, alpha * alpha, linearise, ax, ay, at)
            if omega <= 0.0:
                return (hs_jacobi if serial else hs_jacobi_parallel)(
                    ax, ay, at, u, v, scratch_u, scratch_v, iterations)
        else:
            (hs_coefficients_weighted if serial else hs_coefficients_weighted_parallel)(
                e1, e2, u, v, alpha * alpha, weights[1], ax, ay, at)
            return (hs_jacobi_weighted if serial else hs_jacobi_weighted_parallel)(
                ax, ay, at, *weights, u, v, scratch_u, scratch_v, iterations)
    return hs_sor(ax, ay, at, u, v, iterations, omega)


def _stack(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    # Interleave the planes into the (H, W, 2) result in one pass.
    return cv2.merge([u, v])


class HornSchunck(FlowEstimator):
    """
    Classic single-scale Horn-Schunck (chapter 3.5), as the seed's block.

    Parameters
    ----------
    alpha : float
        Smoothness weight (intensity on 0..1 per px); larger is smoother.
    iterations : int
        Jacobi iterations.
    warm_start : bool
        Start from the previous call's flow instead of zero.
    threads : int
        Numba threads of the kernels (1: serial, 0: all cores); the result
        is the same for every value.

    """

    name = 'hs'
    OPTIONS = {
        'alpha': Option(0.02, float, low=1e-6, high=10.0, doc='smoothness weight'),
        'iterations': Option(100, int, low=1, high=100000, doc='Jacobi iterations'),
        'warm_start': Option(False, bool, doc="start from the previous frame's flow"),
        'threads': THREADS_OPTION,
    }

    def __init__(self, **options) -> None:
        super().__init__(**options)
        self._warm_up()

    def _compute(self, first, second, initial):
        if initial is None:
            u = np.zeros(first.shape, np.float32)
            v = np.zeros(first.shape, np.float32)
        else:
            u = initial[:, :, 0].copy()
            v = initial[:, :, 1].copy()
        u, v = _solve_level(first, second, u, v, self._options['alpha'],
                            self._options['iterations'], False,
                            kernel_threads(self._options['threads']))
        return _stack(u, v)


class HornSchunckPyramid(FlowEstimator):
    """
    Coarse-to-fine Horn-Schunck with bicubic warping and warm start.

    Parameters
    ----------
    alpha : float
        Smoothness weight (intensity on 0..1 per px).
    fine_alpha : float
        Smoothness weight of the ``fine_levels`` finest levels (0: ``alpha``);
        a lower one keeps motion edges sharper where the flow is final.
    fine_levels : int
        Number of finest levels that use ``fine_alpha``.
    edge_sigma : float
        Edge scale ``sigma`` of the image-driven smoothness weight
        ``exp(-|grad I|^2 / sigma^2)`` (intensity 0..1 per px; 0: off, the
        plain eq. 3.8).
    iterations : int
        Jacobi iterations per warp at the finest level.
    fine_sor_omega : float
        0: the finest level runs Jacobi sweeps; else red-black SOR sweeps
        with this relaxation factor (same solution, fewer sweeps for it).
    coarse_iterations : int
        Jacobi iterations per warp at every coarser level (cheap there).
    levels : int
        Pyramid levels, the full-size image included (fewer when the image
        is too small for them).
    warps : int
        Warp-and-solve passes per level.
    median : int
        Median filter side applied to the flow after each warp (0, 3, 5).
    warm_start : bool
        Start from the previous call's flow (video).
    threads : int
        Numba threads of the kernels (1: serial, 0: all cores); the result
        is the same for every value.

    """

    name = 'hs_pyramid'
    OPTIONS = {
        'alpha': Option(0.04, float, low=1e-6, high=10.0, doc='smoothness weight'),
        'fine_alpha': Option(0.0, float, low=0.0, high=10.0,
                             doc='smoothness weight of the finest level(s) (0: alpha)'),
        'fine_levels': Option(1, int, low=1, high=10,
                              doc='number of finest levels that use fine_alpha'),
        'edge_sigma': Option(0.0, float, low=0.0, high=10.0,
                             doc='edge scale of the smoothness weight exp(-|grad I|^2 / '
                             'sigma^2), intensity 0..1 per px (0: off)'),
        'iterations': Option(10, int, low=1, high=100000,
                             doc='Jacobi iterations per warp, finest level'),
        'fine_sor_omega': Option(0.0, float, low=0.0, high=1.99,
                                 doc='finest level solved by red-black SOR with this '
                                 'relaxation factor instead of Jacobi (0: Jacobi; 1: '
                                 'Gauss-Seidel; 1.5-1.9 needs a fraction of the iterations; '
                                 'not with edge_sigma)'),
        'coarse_iterations': Option(20, int, low=1, high=100000,
                                    doc='Jacobi iterations per warp, coarser levels'),
        'levels': Option(4, int, low=1, high=10, doc='pyramid levels'),
        'warps': Option(1, int, low=1, high=20, doc='warps per level'),
        'median': Option(3, int, low=0, high=5, doc='median filter of the flow after each '
                         'warp, 3 or 5 px (0: off)'),
        'warm_start': Option(True, bool, doc="start from the previous frame's flow"),
        'threads': THREADS_OPTION,
    }

    def __init__(self, **options) -> None:
        super().__init__(**options)
        if self._options['median'] not in (0, 3, 5):
            raise ValueError(f"option median: expected 0, 3 or 5, got {self._options['median']}")
        self._warm_up()

    def _compute(self, first, second, initial):
        opts = self._options
        threads = kernel_threads(opts['threads'])
        pyr1 = build_pyramid(first, opts['levels'])
        pyr2 = build_pyramid(second, opts['levels'])
        coarse_shape = pyr1[-1].shape
        if initial is None:
            u = np.zeros(coarse_shape, np.float32)
            v = np.zeros(coarse_shape, np.float32)
        else:
            u, v = resize_flow_field(initial, coarse_shape)
        for level in range(len(pyr1) - 1, -1, -1):
            e1, e2 = pyr1[level], pyr2[level]
            if u.shape != e1.shape:
                u, v = resize_flow(u, v, e1.shape)
            iterations = opts['iterations'] if level == 0 else opts['coarse_iterations']
            alpha = opts['alpha']
            if opts['fine_alpha'] > 0.0 and level < opts['fine_levels']:
                alpha = opts['fine_alpha']
            weights = edge_weights(e1, opts['edge_sigma']) if opts['edge_sigma'] > 0.0 else None
            for _ in range(opts['warps']):
                warped = warp_image(e2, u, v)
                omega = opts['fine_sor_omega'] if level == 0 and weights is None else 0.0
                u, v = _solve_level(e1, warped, u, v, alpha, iterations, True, threads,
                                    omega, weights)
                if opts['median']:
                    # Median filtering of the flow between warps removes the
                    # outliers the linearisation leaves at motion boundaries
                    # (Sun, Roth and Black 2010) without blurring them.
                    u = cv2.medianBlur(u, opts['median'])
                    v = cv2.medianBlur(v, opts['median'])
        return _stack(u, v)
