"""Anisotropic Kalman noise and the Mahalanobis gate: exact covariances, a refused lane jump."""

import numpy as np
import pytest

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.tracking import _Track, Tracker

FPS = 10.0


class LinearMapping:
    """Road = (a u, b v) on every plane: the Jacobian is diag(a, b) everywhere."""

    def __init__(self, a: float, b: float) -> None:
        self.a, self.b = a, b

    def image_to_road(self, u, v, height=0.0):
        """Map pixels linearly."""
        return self.a * np.asarray(u, np.float64), self.b * np.asarray(v, np.float64)


def blob(u, v, w=10, h=6):
    """Return one blob row centred on (u, v)."""
    row = np.zeros(1, BLOB_DTYPE)
    row['u'], row['v'] = u, v
    row['x0'], row['y0'], row['w'], row['h'] = u - (w - 1) / 2.0, v - (h - 1) / 2.0, w, h
    row['area'] = w * h
    return row


def test_process_noise_is_split_along_and_across_the_heading():
    # Zero covariance, velocity along +x: after dt the position covariance is
    # Q_pos = dt^3 / 3 (q_a e e^T + q_l n n^T) = dt^3 / 3 diag(q_a, q_l).
    trk = _Track(np.zeros(2), (0.0, 0.0), np.zeros(4), 0.0, np.zeros((2, 2)), 0.0)
    trk.hits = 2
    trk.s = np.array([0.0, 0.0, 20.0, 0.0])
    trk.P = np.zeros((4, 4))
    trk.predict(0.5, 3.0, 0.1)
    assert trk.P[0, 0] == pytest.approx(0.5 ** 3 / 3 * 3.0)
    assert trk.P[1, 1] == pytest.approx(0.5 ** 3 / 3 * 0.1)
    assert trk.P[2, 2] == pytest.approx(0.5 * 3.0)
    assert trk.P[3, 3] == pytest.approx(0.5 * 0.1)
    assert trk.P[0, 2] == pytest.approx(0.5 ** 2 / 2 * 3.0 + 0.5 * 20.0 * 0.0)
    # Heading at 45 degrees: the same matrix rotated, off-diagonal (q_a - q_l) / 2.
    trk.s = np.array([0.0, 0.0, 10.0, 10.0])
    trk.P = np.zeros((4, 4))
    trk.stamp = 0.0
    trk.predict(0.5, 3.0, 0.1)
    assert trk.P[0, 1] == pytest.approx(0.5 ** 3 / 3 * (3.0 - 0.1) / 2)
    assert trk.P[0, 0] == pytest.approx(trk.P[1, 1])


def test_mahalanobis_distance_of_known_covariance():
    # S = diag(1, 4) + R, R = 0: an offset of 1 along x and of 2 along y are both 1 sigma.
    trk = _Track(np.zeros(2), (0.0, 0.0), np.zeros(4), 0.0, np.zeros((2, 2)), 0.0)
    trk.P = np.diag([1.0, 4.0, 0.0, 0.0])
    d = trk.mahalanobis(np.array([1.0, 0.0, 3.0]), np.array([0.0, 2.0, 4.0]),
                        np.zeros((3, 2, 2)))
    np.testing.assert_allclose(d, [1.0, 1.0, np.sqrt(9.0 + 4.0)])


def test_measurement_covariance_follows_the_mapping_jacobian():
    # R = r^2 I + s^2 J J^T with J = diag(a, b): diag(r^2 + s^2 a^2, r^2 + s^2 b^2).
    tracker = Tracker(LinearMapping(0.05, 0.8), measure_point='centroid', meas_noise=0.1,
                      meas_noise_px=2.0)
    blobs = np.concatenate([blob(100, 50), blob(300, 80)])
    cov = tracker._meas_cov(blobs, blobs['u'], blobs['v'], np.ones(2, bool), np.ones(2))
    expected = np.diag([0.01 + 4 * 0.05 ** 2, 0.01 + 4 * 0.8 ** 2])
    np.testing.assert_allclose(cov, [expected, expected])


def run_lane_jump(tables=None, **kwargs):
    """
    Track a vehicle at 2 m / frame along x in lane y = 0, then its blob jumps 3 m across.

    Road = pixels / 10 (1 px = 0.1 m), image space u = 10 x + 20, v = 10 y + 100
    (the lane's road y is 10 m).
    Frames 0-19: one blob at (2 k, 0); frames 20-22: one blob at (2 k, 3) only
    (the vehicle hidden in a merged blob whose centroid lies in the next lane).
    """
    mapping = LinearMapping(0.1, 0.1)
    tracker = Tracker(mapping, measure_point='centroid', gate=5.0, meas_noise=0.2, **kwargs)
    for k in range(23):
        y = 0.0 if k < 20 else 3.0
        table = tracker.update(blob(10 * 2.0 * k + 20, 10 * y + 100), k / FPS, k)
        if tables is not None:
            tables.append(table)
    return tracker.finish()


def test_isotropic_gate_lets_a_track_jump_lanes():
    hists = run_lane_jump()
    first = [h for h in hists if h.frame[0] == 0][0].arrays()
    # The 3 m jump is inside the 5 m gate: the track follows it.
    assert first['y'][-1] == pytest.approx(13.0)


def test_mahalanobis_gate_refuses_a_sideways_jump_and_coasts_unmeasured():
    tables = []
    hists = run_lane_jump(tables, gate_sigma=3.0, lateral_accel_noise=0.05)
    first = [h for h in hists if h.frame[0] == 0][0].arrays()
    # Its history ends where it was last seen: the frames it only coasted
    # through are not reported.
    assert first['frame'][-1] == 19 and first['measured'][-1]
    np.testing.assert_allclose(first['vx'][19], 20.0, rtol=1e-3)
    # Frames 20-22, live: coasting in its own lane, straight on, not measured.
    rows = [table[table['id'] == first_id] for table, first_id in
            zip(tables[20:], [tables[19]['id'][0]] * 3)]
    assert all(len(row) == 1 and not row['measured'][0] for row in rows)
    np.testing.assert_allclose([row['y'][0] for row in rows], 10.0, atol=0.05)
    # Along the heading the same gate still accepts a 1 m (along-track) surprise.
    mapping = LinearMapping(0.1, 0.1)
    tracker = Tracker(mapping, measure_point='centroid', gate=5.0, gate_sigma=3.0,
                      lateral_accel_noise=0.05, meas_noise=0.2, accel_noise=30.0)
    for k in range(21):
        x = 2.0 * k + (1.0 if k == 20 else 0.0)
        tracker.update(blob(10 * x + 20, 100), k / FPS, k)
    (hist,) = tracker.finish()
    assert hist.measured[-1] and hist.x[-1] == pytest.approx(2.0 * 20 + 1.0 + 2.0)
    assert hist.frame[-1] == 20
