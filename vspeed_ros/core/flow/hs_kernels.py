"""
Numba kernels of Horn-Schunck: the derivative cube and the Jacobi sweep.

Notation of the dissertation's chapter 3.5 (Horn and Schunck, 1981): ``E`` is
the intensity, ``i`` the row, ``j`` the column, ``k`` the frame. The kernels
are float32, compiled once and cached on disk (``cache=True``); each comes
in a serial form and a ``_parallel`` form (``parallel=True``) that splits the
rows over numba's threads with ``prange``. Every row of the coefficients and
of a Jacobi sweep depends only on the previous sweep, so the row split
changes no arithmetic: both forms give the same numbers.
"""

import numba
import numpy as np

# fastmath without 'reassoc': the loops are element-wise and vectorise without
# it, and the cube sums stay exact (equal frames give It = 0 exactly).
_FASTMATH = {'nnan', 'ninf', 'nsz', 'arcp', 'contract', 'afn'}
_JIT = {'cache': True, 'fastmath': _FASTMATH, 'error_model': 'numpy', 'nogil': True}
# The same options with the rows split over numba's thread pool (prange).
_JIT_PARALLEL = dict(_JIT, parallel=True)

# Weights of the neighbour average (eq. 3.7): 1/6 for the four edge
# neighbours, 1/12 for the four corner neighbours.
SIXTH = np.float32(1.0 / 6.0)
TWELFTH = np.float32(1.0 / 12.0)
QUARTER = np.float32(0.25)

#: Sweeps of the serial Jacobi run per pass over the image (temporal
#: blocking): the rows in between stay in cache, (BLOCK_SWEEPS - 1) x 3
#: rows of u and v (170 kB at 1920 px wide).
BLOCK_SWEEPS = 8


@numba.njit(inline='always', **_JIT)
def _cube(a00, a01, a10, a11, b00, b01, b10, b11, u00, v00, u11, v11, x0, y0, x1, y1,
          xmax, ymax, alpha2, linearise):
    # Corners E(i+r, j+c, k) = a_rc and E(i+r, j+c, k+1) = b_rc of the cube;
    # u00, v00 the warp at (i, j) = (y0, x0), u11, v11 at (i+1, j+1) = (y1, x1).
    # Derivative estimates over the 2x2x2 cube (eq. 3.6), borders replicated:
    # Ix = 1/4 [E(i,j+1,k) - E(i,j,k) + E(i+1,j+1,k) - E(i+1,j,k) + same at k+1]
    ix = QUARTER * ((a01 - a00) + (a11 - a10) + (b01 - b00) + (b11 - b10))
    # Iy = 1/4 [E(i+1,j,k) - E(i,j,k) + E(i+1,j+1,k) - E(i,j+1,k) + same at k+1]
    iy = QUARTER * ((a10 - a00) + (a11 - a01) + (b10 - b00) + (b11 - b01))
    # It = 1/4 [sum of the four E(., ., k+1) - sum of the four E(., ., k)]
    it = QUARTER * ((b00 - a00) + (b01 - a01) + (b10 - a10) + (b11 - a11))
    keep = np.float32(1.0)
    if linearise:
        # I2(x + u0 + du) ~ I2w + Ix du: the constraint on the total flow
        # u = u0 + du is Ix u + Iy v + (It - Ix u0 - Iy v0) = 0.
        it -= ix * u00 + iy * v00
        # Where the cube was warped from outside the image, I2w is border
        # replication, not data: the data term is dropped (keep = 0) and the
        # smoothness term fills the flow in.
        xa = x0 + u00
        ya = y0 + v00
        xb = x1 + u11
        yb = y1 + v11
        inside = (xa >= 0) & (xa <= xmax) & (ya >= 0) & (ya <= ymax) \
            & (xb >= 0) & (xb <= xmax) & (yb >= 0) & (yb <= ymax)
        keep = np.float32(1.0) if inside else np.float32(0.0)
    # Reciprocal denominator precomputed once per frame (eq. 3.8):
    # Ix (Ix ubar + Iy vbar + It) / (a^2 + Ix^2 + Iy^2)
    #   = (Ix s) ((Ix s) ubar + (Iy s) vbar + It s),  s = (a^2 + Ix^2 + Iy^2)^(-1/2)
    s = keep / np.sqrt(alpha2 + ix * ix + iy * iy)
    return ix * s, iy * s, it * s


@numba.njit(**_JIT)
def _local_alpha2(a2, wsum, i, j):
    # The smoothness weight of pixel (i, j): alpha^2, or alpha^2 W_p of the
    # edge-aware term (hs_edge_kernels) when a weight image is given. Numba
    # compiles the two cases apart: `wsum is None` is decided at compile time.
    if wsum is None:
        return a2
    return a2 * wsum[i, j]


@numba.njit(**_JIT)
def _coefficient_row(i, e1, e2, u0, v0, a2, wsum, linearise, ax, ay, at):
    # Row i of the scaled derivatives (eq. 3.6, 3.8); it reads rows i and i+1.
    # wsum: None, or the (H, W) local weight W_p that scales alpha^2 per pixel.
    height, width = e1.shape
    # Coordinates in float32 so that the bounds test stays in single precision.
    xmax = np.float32(width - 1)
    ymax = np.float32(height - 1)
    ip = min(i + 1, height - 1)
    y0 = np.float32(i)
    y1 = np.float32(ip)
    e1a, e1b, e2a, e2b = e1[i], e1[ip], e2[i], e2[ip]
    u0a, v0a, u0b, v0b = u0[i], v0[i], u0[ip], v0[ip]
    axr, ayr, atr = ax[i], ay[i], at[i]
    for j in range(width - 1):
        axr[j], ayr[j], atr[j] = _cube(
            e1a[j], e1a[j + 1], e1b[j], e1b[j + 1], e2a[j], e2a[j + 1], e2b[j], e2b[j + 1],
            u0a[j], v0a[j], u0b[j + 1], v0b[j + 1], np.float32(j), y0, np.float32(j + 1), y1,
            xmax, ymax, _local_alpha2(a2, wsum, i, j), linearise)
    # Last column: the cube's column j+1 is replicated.
    last = width - 1
    axr[last], ayr[last], atr[last] = _cube(
        e1a[last], e1a[last], e1b[last], e1b[last], e2a[last], e2a[last], e2b[last], e2b[last],
        u0a[last], v0a[last], u0b[last], v0b[last], xmax, y0, xmax, y1, xmax, ymax,
        _local_alpha2(a2, wsum, i, last), linearise)


@numba.njit(**_JIT)
def hs_coefficients(e1: np.ndarray, e2: np.ndarray, u0: np.ndarray, v0: np.ndarray,
                    alpha2: float, linearise: bool, ax: np.ndarray, ay: np.ndarray,
                    at: np.ndarray) -> None:
    """
    Compute the scaled derivatives the Jacobi sweep needs, in place.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        ``(H, W)`` float32 frames k and k+1 (k+1 possibly warped).
    u0, v0 : numpy.ndarray
        ``(H, W)`` float32 flow the frame k+1 was warped by.
    alpha2 : float
        Smoothness weight alpha squared.
    linearise : bool
        Subtract ``Ix u0 + Iy v0`` from ``It`` (warped pyramid levels) and
        drop the data term where the warp reached outside the image.
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 outputs ``Ix s``, ``Iy s``, ``It s`` with
        ``s = 1 / sqrt(alpha^2 + Ix^2 + Iy^2)``.

    """
    a2 = np.float32(alpha2)
    for i in range(e1.shape[0]):
        _coefficient_row(i, e1, e2, u0, v0, a2, None, linearise, ax, ay, at)


@numba.njit(**_JIT_PARALLEL)
def hs_coefficients_parallel(e1: np.ndarray, e2: np.ndarray, u0: np.ndarray, v0: np.ndarray,
                             alpha2: float, linearise: bool, ax: np.ndarray, ay: np.ndarray,
                             at: np.ndarray) -> None:
    """
    Compute the coefficients of :func:`hs_coefficients`, rows over threads.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        ``(H, W)`` float32 frames k and k+1 (k+1 possibly warped).
    u0, v0 : numpy.ndarray
        ``(H, W)`` float32 flow the frame k+1 was warped by.
    alpha2 : float
        Smoothness weight alpha squared.
    linearise : bool
        As :func:`hs_coefficients`.
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 outputs, equal to those of :func:`hs_coefficients`.

    """
    a2 = np.float32(alpha2)
    for i in numba.prange(e1.shape[0]):
        _coefficient_row(i, e1, e2, u0, v0, a2, None, linearise, ax, ay, at)


@numba.njit(inline='always', **_JIT)
def _update(j, jm, jp, ua, ub, uc, va, vb, vc, axr, ayr, atr, du, dv):
    # Neighbour averages (eq. 3.7), rows a = i-1, b = i, c = i+1.
    ubar = (ua[j] + uc[j] + ub[jm] + ub[jp]) * SIXTH \
        + (ua[jm] + ua[jp] + uc[jm] + uc[jp]) * TWELFTH
    vbar = (va[j] + vc[j] + vb[jm] + vb[jp]) * SIXTH \
        + (va[jm] + va[jp] + vc[jm] + vc[jp]) * TWELFTH
    # Jacobi step (eq. 3.8): u = ubar - Ix (Ix ubar + Iy vbar + It) / (a^2 + Ix^2 + Iy^2)
    p = axr[j] * ubar + ayr[j] * vbar + atr[j]
    du[j] = ubar - axr[j] * p
    dv[j] = vbar - ayr[j] * p


@numba.njit(**_JIT)
def _row_update(ua, ub, uc, va, vb, vc, axr, ayr, atr, dur, dvr):
    # One row of a Jacobi sweep from the previous sweep's rows i-1, i, i+1.
    width = axr.shape[0]
    # Borders replicated: the missing neighbour is the pixel itself.
    _update(0, 0, 1, ua, ub, uc, va, vb, vc, axr, ayr, atr, dur, dvr)
    for j in range(1, width - 1):
        _update(j, j - 1, j + 1, ua, ub, uc, va, vb, vc, axr, ayr, atr, dur, dvr)
    _update(width - 1, width - 2, width - 1, ua, ub, uc, va, vb, vc, axr, ayr, atr,
            dur, dvr)


@numba.njit(**_JIT)
def _sweep_row(i, ax, ay, at, su, sv, du, dv):
    # Row i of one Jacobi sweep: reads rows i-1, i, i+1 of the previous flow.
    height = ax.shape[0]
    im = max(i - 1, 0)
    ip = min(i + 1, height - 1)
    _row_update(su[im], su[i], su[ip], sv[im], sv[i], sv[ip], ax[i], ay[i], at[i],
                du[i], dv[i])


@numba.njit(**_JIT)
def _sweeps_blocked(ax, ay, at, su, sv, du, dv, depth, ring_u, ring_v):
    # `depth` sweeps in one pass over the rows (temporal blocking). Sweep s
    # (1..depth) runs one row behind sweep s-1: at step t it computes row
    # r = t - s + 1, whose neighbours r-1, r, r+1 in sweep s-1 are done. The
    # rows of the sweeps in between live in rings of three rows (row r in
    # slot r % 3), so each pixel's coefficients and flow cross main memory
    # once per `depth` sweeps instead of once per sweep. Every row gets the
    # arithmetic of a plain sweep (_sweep_row): the result equals `depth`
    # passes of _sweep_parallel.
    height = ax.shape[0]
    for t in range(height + depth - 1):
        for s in range(1, depth + 1):
            r = t - s + 1
            if r < 0 or r >= height:
                continue
            rm = max(r - 1, 0)
            rp = min(r + 1, height - 1)
            if s == 1:
                ua, ub, uc, va, vb, vc = su[rm], su[r], su[rp], sv[rm], sv[r], sv[rp]
            else:
                pu, pv = ring_u[s - 2], ring_v[s - 2]
                ua, ub, uc = pu[rm % 3], pu[r % 3], pu[rp % 3]
                va, vb, vc = pv[rm % 3], pv[r % 3], pv[rp % 3]
            if s == depth:
                dur, dvr = du[r], dv[r]
            else:
                dur, dvr = ring_u[s - 1][r % 3], ring_v[s - 1][r % 3]
            _row_update(ua, ub, uc, va, vb, vc, ax[r], ay[r], at[r], dur, dvr)


@numba.njit(**_JIT_PARALLEL)
def _sweep_parallel(ax, ay, at, su, sv, du, dv):
    # The rows of one sweep are independent (Jacobi, not Gauss-Seidel).
    for i in numba.prange(ax.shape[0]):
        _sweep_row(i, ax, ay, at, su, sv, du, dv)


@numba.njit(**_JIT)
def hs_jacobi(ax: np.ndarray, ay: np.ndarray, at: np.ndarray, u: np.ndarray, v: np.ndarray,
              u_tmp: np.ndarray, v_tmp: np.ndarray,
              iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Run Jacobi iterations of eq. 3.8 with two alternating buffers.

    Parameters
    ----------
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 coefficients from :func:`hs_coefficients`.
    u, v : numpy.ndarray
        ``(H, W)`` float32 initial flow (overwritten).
    u_tmp, v_tmp : numpy.ndarray
        ``(H, W)`` float32 scratch buffers (overwritten).
    iterations : int
        Number of sweeps.

    Returns
    -------
    tuple of numpy.ndarray
        The buffers (``u, v`` or ``u_tmp, v_tmp``) that hold the result.

    """
    src_u, src_v, dst_u, dst_v = u, v, u_tmp, v_tmp
    depth = max(1, min(iterations, BLOCK_SWEEPS))
    ring_u = np.empty((depth - 1, 3, ax.shape[1]), np.float32)
    ring_v = np.empty((depth - 1, 3, ax.shape[1]), np.float32)
    done = 0
    while done < iterations:
        block = min(depth, iterations - done)
        _sweeps_blocked(ax, ay, at, src_u, src_v, dst_u, dst_v, block, ring_u, ring_v)
        src_u, dst_u = dst_u, src_u
        src_v, dst_v = dst_v, src_v
        done += block
    return src_u, src_v


@numba.njit(**_JIT)
def hs_jacobi_parallel(ax: np.ndarray, ay: np.ndarray, at: np.ndarray, u: np.ndarray,
                       v: np.ndarray, u_tmp: np.ndarray, v_tmp: np.ndarray,
                       iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Run the iterations of :func:`hs_jacobi`, each sweep's rows over threads.

    Parameters
    ----------
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 coefficients.
    u, v : numpy.ndarray
        ``(H, W)`` float32 initial flow (overwritten).
    u_tmp, v_tmp : numpy.ndarray
        ``(H, W)`` float32 scratch buffers (overwritten).
    iterations : int
        Number of sweeps.

    Returns
    -------
    tuple of numpy.ndarray
        The buffers that hold the result, equal to those of :func:`hs_jacobi`.

    """
    src_u, src_v, dst_u, dst_v = u, v, u_tmp, v_tmp
    for _ in range(iterations):
        # One parallel region per sweep: the sweeps themselves are sequential.
        _sweep_parallel(ax, ay, at, src_u, src_v, dst_u, dst_v)
        src_u, dst_u = dst_u, src_u
        src_v, dst_v = dst_v, src_v
    return src_u, src_v


@numba.njit(**_JIT)
def _sor_row(i, colour, ax, ay, at, u, v, gains, keeps, row_u, row_v):
    # Row i of one colour of a red-black sweep, in place: the pixels with
    # (i + j) % 2 == colour. Their four edge neighbours are of the other
    # colour; the corner neighbours of eq. 3.7 share the colour, so the row
    # above is read already updated (Gauss-Seidel order within the colour).
    # The row's pointwise solve is computed for the whole row into row_u,
    # row_v by the Jacobi row update (vectorised: no write aliases a read),
    # then the pixels of the colour take it over-relaxed,
    # u <- (1 - w) u + w (ubar - Ix (Ix ubar + Iy vbar + It) / (a^2 + Ix^2 + Iy^2)),
    # and the others keep theirs: u <- 1 u + 0 (...), exact. The weights of
    # the row's parity (gains w or 0, keeps 1 - w or 1) make the blend one
    # vectorised loop instead of a loop over every other pixel.
    height = ax.shape[0]
    im = max(i - 1, 0)
    ip = min(i + 1, height - 1)
    ub, vb = u[i], v[i]
    _row_update(u[im], ub, u[ip], v[im], vb, v[ip], ax[i], ay[i], at[i], row_u, row_v)
    parity = (colour + i) % 2
    gain, keep = gains[parity], keeps[parity]
    for j in range(ub.shape[0]):
        ub[j] = keep[j] * ub[j] + gain[j] * row_u[j]
        vb[j] = keep[j] * vb[j] + gain[j] * row_v[j]


@numba.njit(**_JIT)
def _sor_sweeps_blocked(ax, ay, at, u, v, sweeps, gains, keeps, row_u, row_v):
    # `sweeps` red-black sweeps in one pass over the rows, in place (temporal
    # blocking, as _sweeps_blocked for Jacobi). Sweep s at step t updates the
    # red row r = t - 2 s, then the black row r - 1. That is the order of
    # whole sweeps, each a red then a black half sweep: the red row r of
    # sweep s reads the black rows r - 1, r, r + 1 of sweep s - 1 (its row
    # r + 1 was done by sweep s - 1 at this very step, just before) and the
    # black row r - 1 reads the red rows r - 2, r - 1, r of its own sweep; no
    # row is overwritten before every update that reads its older value ran.
    # The rows in between stay in cache.
    height = ax.shape[0]
    for t in range(height + 2 * sweeps - 1):
        for s in range(sweeps):
            r = t - 2 * s
            if 0 <= r < height:
                _sor_row(r, 0, ax, ay, at, u, v, gains, keeps, row_u, row_v)
            if 0 <= r - 1 < height:
                _sor_row(r - 1, 1, ax, ay, at, u, v, gains, keeps, row_u, row_v)


@numba.njit(**_JIT)
def hs_sor(ax: np.ndarray, ay: np.ndarray, at: np.ndarray, u: np.ndarray, v: np.ndarray,
           iterations: int, omega: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Run red-black SOR iterations of eq. 3.8 in place (a faster solver than Jacobi).

    Each iteration updates the "red" pixels (``(i + j)`` even) from their
    neighbours, then the "black" ones from the new red values, each update
    over-relaxed by ``omega``. It converges to the same discrete
    Horn-Schunck solution as :func:`hs_jacobi` (the system is symmetric
    positive definite: block SOR converges for ``0 < omega < 2``), in far
    fewer iterations; ``omega = 1`` is red-black Gauss-Seidel. Up to
    :data:`BLOCK_SWEEPS` iterations run in one pass over the rows, with the
    result of as many whole sweeps.

    Parameters
    ----------
    ax, ay, at : numpy.ndarray
        ``(H, W)`` float32 coefficients from :func:`hs_coefficients`.
    u, v : numpy.ndarray
        ``(H, W)`` float32 initial flow, overwritten with the result.
    iterations : int
        Number of red-black sweeps.
    omega : float
        Relaxation factor in (0, 2).

    Returns
    -------
    tuple of numpy.ndarray
        ``u, v`` (the same buffers).

    """
    width = ax.shape[1]
    w = np.float32(omega)
    # Blend weights of the pixels of each column parity: w and 1 - w on the
    # colour's pixels, 0 and 1 on the others.
    gains = np.zeros((2, width), np.float32)
    keeps = np.ones((2, width), np.float32)
    for parity in range(2):
        for j in range(parity, width, 2):
            gains[parity, j] = w
            keeps[parity, j] = np.float32(1.0) - w
    row_u = np.empty(width, np.float32)
    row_v = np.empty(width, np.float32)
    done = 0
    while done < iterations:
        block = min(BLOCK_SWEEPS, iterations - done)
        _sor_sweeps_blocked(ax, ay, at, u, v, block, gains, keeps, row_u, row_v)
        done += block
    return u, v
