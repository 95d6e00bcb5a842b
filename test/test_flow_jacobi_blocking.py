"""The serial Jacobi runs its sweeps in blocks (temporal blocking): same numbers as one by one."""

import numpy as np
import pytest

from vspeed_ros.core.flow.horn_schunck import numba_threads
from vspeed_ros.core.flow.hs_kernels import (BLOCK_SWEEPS, hs_coefficients, hs_jacobi,
                                             hs_jacobi_parallel)


def one_sweep_at_a_time(coefficients, u0, v0, iterations):
    """Return the flow after ``iterations`` plain sweeps, one pass over the image each."""
    with numba_threads(1):
        return hs_jacobi_parallel(*coefficients, u0.copy(), v0.copy(), np.empty_like(u0),
                                  np.empty_like(u0), iterations)


@pytest.mark.parametrize('shape', [(1, 9), (2, 7), (5, 2), (40, 33), (97, 131)])
@pytest.mark.parametrize('iterations', [1, 2, BLOCK_SWEEPS - 1, BLOCK_SWEEPS,
                                        BLOCK_SWEEPS + 1, 3 * BLOCK_SWEEPS + 5])
def test_blocked_sweeps_equal_plain_sweeps(shape, iterations):
    # Fewer rows than sweeps in a block, a block and a remainder, several
    # blocks: every row of every sweep must see the neighbours a plain sweep
    # sees, bit for bit.
    rng = np.random.default_rng(sum(shape) + iterations)
    e1, e2 = (rng.random(shape, dtype=np.float32) for _ in range(2))
    u0, v0 = ((2.0 * rng.standard_normal(shape)).astype(np.float32) for _ in range(2))
    coefficients = [np.empty_like(e1) for _ in range(3)]
    hs_coefficients(e1, e2, u0, v0, 1e-3, True, *coefficients)
    expected = one_sweep_at_a_time(coefficients, u0, v0, iterations)
    got = hs_jacobi(*coefficients, u0.copy(), v0.copy(), np.empty_like(e1), np.empty_like(e1),
                    iterations)
    for ours, theirs in zip(got, expected):
        np.testing.assert_array_equal(ours, theirs)
    assert not np.array_equal(got[0], u0)
