"""Threaded Horn-Schunck: the row-parallel kernels give the serial kernels' numbers."""

from flow_reference import uniform
import numba
import numpy as np
import pytest

from vspeed_ros.core.flow import make_flow_estimator
from vspeed_ros.core.flow.horn_schunck import kernel_threads, numba_threads
from vspeed_ros.core.flow.hs_edge_kernels import (edge_weights, hs_coefficients_weighted,
                                                  hs_coefficients_weighted_parallel,
                                                  hs_jacobi_weighted,
                                                  hs_jacobi_weighted_parallel)
from vspeed_ros.core.flow.hs_kernels import (hs_coefficients, hs_coefficients_parallel,
                                             hs_jacobi, hs_jacobi_parallel)
from vspeed_ros.core.flow.synthetic import endpoint_error, shifted_pair

# The parallel path needs a pool of at least two numba threads.
needs_two_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                       reason='numba thread pool has one thread')


def with_threads(count, function, *args):
    """Call ``function(*args)`` with ``count`` numba threads, then restore."""
    with numba_threads(count):
        return function(*args)


def random_level(shape, seed):
    """Return two random frames and a random warp flow, float32."""
    rng = np.random.default_rng(seed)
    e1 = rng.random(shape, dtype=np.float32)
    e2 = rng.random(shape, dtype=np.float32)
    u0 = (3.0 * rng.standard_normal(shape)).astype(np.float32)
    v0 = (3.0 * rng.standard_normal(shape)).astype(np.float32)
    return e1, e2, u0, v0


def checked_coefficients(serial_kernel, parallel_kernel, *args):
    """
    Run a coefficient kernel serially and over two threads, check the two equal.

    Parameters
    ----------
    serial_kernel, parallel_kernel : callable
        The kernel's two forms.
    *args
        Their arguments before the three outputs (``e1`` first).

    Returns
    -------
    list of numpy.ndarray
        The serial outputs ``Ix s, Iy s, It s``.

    """
    serial = [np.empty_like(args[0]) for _ in range(3)]
    parallel = [np.full_like(args[0], np.nan) for _ in range(3)]
    serial_kernel(*args, *serial)
    with_threads(2, parallel_kernel, *args, *parallel)
    for ours, theirs in zip(parallel, serial):
        np.testing.assert_array_equal(ours, theirs)
    return serial


def checked_jacobi(serial_solver, parallel_solver, before, u0, v0, iterations):
    """
    Run a Jacobi solver serially and over two threads, check the two equal.

    Parameters
    ----------
    serial_solver, parallel_solver : callable
        The solver's two forms.
    before : sequence
        Their arguments before the flow buffers (coefficients, weights).
    u0, v0 : numpy.ndarray
        Starting flow (copied).
    iterations : int
        Sweeps.

    Returns
    -------
    tuple of numpy.ndarray
        The serial solver's ``u, v``.

    """
    flows = []
    for function, count in ((serial_solver, 1), (parallel_solver, 2)):
        buffers = (u0.copy(), v0.copy(), np.empty_like(u0), np.empty_like(u0))
        flows.append(with_threads(count, function, *before, *buffers, iterations))
    for ours, theirs in zip(flows[1], flows[0]):
        np.testing.assert_array_equal(ours, theirs)
    return flows[0]


@needs_two_threads
@pytest.mark.parametrize('linearise', [False, True])
def test_parallel_kernels_equal_serial_kernels(linearise):
    # 97 rows do not split evenly over two threads; the warp reaches outside
    # the image in places, so both branches of the data term are exercised.
    e1, e2, u0, v0 = random_level((97, 131), seed=11)
    serial = checked_coefficients(hs_coefficients, hs_coefficients_parallel,
                                  e1, e2, u0, v0, 1e-3, linearise)
    assert np.count_nonzero(serial[2]) > 0.5 * e1.size
    # An odd number of sweeps: the result lies in the scratch buffers.
    u, _ = checked_jacobi(hs_jacobi, hs_jacobi_parallel, serial, u0, v0, 7)
    assert not np.array_equal(u, u0)


@needs_two_threads
def test_parallel_edge_kernels_equal_serial_kernels():
    e1, e2, u0, v0 = random_level((81, 120), seed=12)
    g, wsum = edge_weights(e1, 0.05)
    serial = checked_coefficients(hs_coefficients_weighted, hs_coefficients_weighted_parallel,
                                  e1, e2, u0, v0, 1e-3, wsum)
    checked_jacobi(hs_jacobi_weighted, hs_jacobi_weighted_parallel, (*serial, g, wsum),
                   u0, v0, 6)


@needs_two_threads
@pytest.mark.parametrize('options', [{}, {'edge_sigma': 0.05}, {'warps': 2, 'median': 5}])
def test_pyramid_threads_two_gives_the_serial_flow_on_a_known_shift(options):
    # Seeded texture moved by exactly (1.3, -0.7) px; 192x256 puts the two
    # finest levels on the parallel kernels (the coarser ones stay serial).
    shape = (192, 256)
    prev, next_ = shifted_pair(shape, (1.3, -0.7), seed=7)
    serial = make_flow_estimator('hs_pyramid', threads=1, **options).compute(prev, next_)
    threaded = make_flow_estimator('hs_pyramid', threads=2, **options).compute(prev, next_)
    np.testing.assert_allclose(threaded, serial, rtol=0, atol=1e-6)
    assert endpoint_error(threaded, uniform(shape, (1.3, -0.7))) <= 0.05


@needs_two_threads
def test_classic_threads_all_cores_gives_the_serial_flow():
    prev, next_ = shifted_pair((90, 120), (0.4, 0.2), seed=8)
    serial = make_flow_estimator('hs', iterations=60).compute(prev, next_)
    threaded = make_flow_estimator('hs', iterations=60, threads=0).compute(prev, next_)
    np.testing.assert_allclose(threaded, serial, rtol=0, atol=1e-6)
    assert np.abs(serial).max() > 0.1


def test_threads_default_is_serial_and_counts_are_capped_by_the_pool():
    assert make_flow_estimator('hs_pyramid').options['threads'] == 1
    assert make_flow_estimator('hs').options['threads'] == 1
    pool = numba.config.NUMBA_NUM_THREADS
    assert kernel_threads(1) == 1
    assert kernel_threads(0) == pool
    assert kernel_threads(pool + 5) == pool


@pytest.mark.parametrize('value', [-1, 1.5, 'two', True])
def test_bad_threads_are_refused(value):
    with pytest.raises(ValueError, match='option threads'):
        make_flow_estimator('hs_pyramid', threads=value)


@needs_two_threads
def test_numba_threads_sets_the_count_for_the_body_only():
    before = numba.get_num_threads()
    with numba_threads(1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before
    with pytest.raises(RuntimeError):
        with numba_threads(1):
            raise RuntimeError('body failed')
    assert numba.get_num_threads() == before
