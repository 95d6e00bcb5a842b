"""Edge-aware and finest-level smoothness of hs_pyramid against known answers."""

from flow_reference import AVERAGE, cube_derivatives
import numpy as np
import pytest
from scipy import ndimage

from vspeed_ros.core.flow import make_flow_estimator
from vspeed_ros.core.flow.synthetic import endpoint_error, shifted_pair, side_by_side_pair

# Single level, one warp by zero, no median: the pyramid is one eq. 3.8 solve.
ONE_LEVEL = {'levels': 1, 'warps': 1, 'median': 0, 'warm_start': False}


def reference_edge_aware(e1, e2, alpha, sigma, iterations):
    """
    Compute the edge-aware Horn-Schunck flow the straightforward way, float64.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        The two frames.
    alpha : float
        Smoothness weight.
    sigma : float
        Edge scale of ``g = exp(-|grad I|^2 / sigma^2)``.
    iterations : int
        Jacobi iterations.

    Returns
    -------
    tuple of numpy.ndarray
        u and v.

    """
    # Eq. 3.6: first differences averaged over the 2x2x2 cube.
    ix, iy, it = cube_derivatives(e1, e2)
    # Diffusivity from central differences of frame k, borders replicated.
    c = np.pad(e1.astype(np.float64), 1, mode='edge')
    gx = 0.5 * (c[1:-1, 2:] - c[1:-1, :-2])
    gy = 0.5 * (c[2:, 1:-1] - c[:-2, 1:-1])
    g = np.maximum(np.exp(-(gx ** 2 + gy ** 2) / sigma ** 2), 1e-4)
    gbar = ndimage.convolve(g, AVERAGE, mode='nearest')
    weight = 0.5 * (g + gbar)
    u = np.zeros_like(ix)
    v = np.zeros_like(ix)
    for _ in range(iterations):
        # ubar_w = (g ubar + sum_n k_n g_n u_n) / (g + gbar)
        ubar = (g * ndimage.convolve(u, AVERAGE, mode='nearest')
                + ndimage.convolve(g * u, AVERAGE, mode='nearest')) / (g + gbar)
        vbar = (g * ndimage.convolve(v, AVERAGE, mode='nearest')
                + ndimage.convolve(g * v, AVERAGE, mode='nearest')) / (g + gbar)
        # Eq. 3.8 with the local weight alpha^2 W_p.
        common = (ix * ubar + iy * vbar + it) / (alpha ** 2 * weight + ix ** 2 + iy ** 2)
        u = ubar - ix * common
        v = vbar - iy * common
    return u, v


def test_edge_aware_matches_reference():
    prev, next_, _ = side_by_side_pair((48, 64), x0=8, y0=8, size=(24, 12), speeds=(1, 0))
    flow = make_flow_estimator('hs_pyramid', alpha=0.05, edge_sigma=0.05, iterations=30,
                               **ONE_LEVEL).compute(prev, next_)
    u, v = reference_edge_aware(prev, next_, 0.05, 0.05, 30)
    scale = max(float(np.abs(u).max()), float(np.abs(v).max()))
    assert np.abs(flow[..., 0] - u).max() <= 2e-5 * scale + 1e-6
    assert np.abs(flow[..., 1] - v).max() <= 2e-5 * scale + 1e-6


def test_edge_aware_with_flat_diffusivity_is_plain_horn_schunck():
    # sigma much larger than any gradient: g = 1, W_p = 1, eq. 3.8 unchanged.
    prev, next_ = shifted_pair((60, 80), (0.6, -0.3))
    plain = make_flow_estimator('hs_pyramid').compute(prev, next_)
    flat = make_flow_estimator('hs_pyramid', edge_sigma=10.0).compute(prev, next_)
    assert np.abs(flat - plain).max() < 1e-4


def test_side_by_side_flow_edge_is_sharper():
    prev, next_, truth = side_by_side_pair()
    # Rows within 3 px of the line where the two vehicles' flows meet.
    band = np.zeros(truth.shape[:2], bool)
    band[58 - 3:58 + 3, 30:94] = True
    plain = make_flow_estimator('hs_pyramid').compute(prev, next_)
    edges = make_flow_estimator('hs_pyramid', edge_sigma=0.05).compute(prev, next_)
    assert endpoint_error(edges, truth, band) < 0.7 * endpoint_error(plain, truth, band)
    # Across the meeting line (column 60, rows 50..66) the jump 4 -> 6 px/frame
    # happens within 2 rows with edges, against a ramp over 3 or more without.
    profile = edges[50:66, 60, 0]
    assert np.count_nonzero((profile > 4.5) & (profile < 5.5)) <= 1
    assert abs(float(np.median(edges[32:56, 40:90, 0])) - 4.0) < 0.1
    assert abs(float(np.median(edges[60:84, 40:90, 0])) - 6.0) < 0.1


@pytest.mark.parametrize('options', [{'edge_sigma': 0.05}, {'fine_alpha': 0.01},
                                     {'edge_sigma': 0.02, 'fine_alpha': 0.02,
                                      'fine_levels': 2}])
def test_zero_motion_stays_zero(options):
    prev, _ = shifted_pair((60, 80), (0.0, 0.0))
    flow = make_flow_estimator('hs_pyramid', **options).compute(prev, prev.copy())
    assert np.abs(flow).max() == 0.0


@pytest.mark.parametrize('shift', [(2.0, 0.0), (1.3, -0.7)])
@pytest.mark.parametrize('options', [{'edge_sigma': 0.05}, {'fine_alpha': 0.02}])
def test_exact_shift_still_recovered(shift, options):
    prev, next_ = shifted_pair((120, 160), shift)
    truth = np.zeros((120, 160, 2), np.float32)
    truth[..., 0], truth[..., 1] = shift
    flow = make_flow_estimator('hs_pyramid', **options).compute(prev, next_)
    inner = np.zeros((120, 160), bool)
    inner[8:-8, 8:-8] = True
    assert endpoint_error(flow, truth, inner) < 0.05


def test_fine_alpha_is_used_at_the_finest_level_only():
    prev, next_ = shifted_pair((60, 80), (0.4, 0.2))
    # fine_alpha equal to alpha changes nothing; another value changes the flow.
    same = make_flow_estimator('hs_pyramid', fine_alpha=0.04).compute(prev, next_)
    plain = make_flow_estimator('hs_pyramid').compute(prev, next_)
    other = make_flow_estimator('hs_pyramid', fine_alpha=0.01).compute(prev, next_)
    assert np.array_equal(same, plain)
    assert np.abs(other - plain).max() > 1e-4
    # With one level, fine_alpha is the alpha of the only solve.
    single = make_flow_estimator('hs_pyramid', fine_alpha=0.01, **ONE_LEVEL)
    direct = make_flow_estimator('hs_pyramid', alpha=0.01, **ONE_LEVEL)
    assert np.array_equal(single.compute(prev, next_), direct.compute(prev, next_))


@pytest.mark.parametrize('options', [{'edge_sigma': -0.1}, {'fine_alpha': -1.0},
                                     {'fine_levels': 0}])
def test_bad_options_raise(options):
    with pytest.raises(ValueError):
        make_flow_estimator('hs_pyramid', **options)
