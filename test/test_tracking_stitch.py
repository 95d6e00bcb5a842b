"""
Track stitching (``tracking.stitch_s``): a vehicle unseen for a while stays one vehicle.

Blob tables in image space (pixels, 10 frames/s, gate 40 px): a vehicle moves
at a known speed, its blobs vanish for a gap (a far vehicle whose blob fades),
then come back where it would be. With stitching it is one track (one id, one
history, the exact speed over both parts); without, two. A vehicle in the next
lane, one going the other way, or one at twice the speed is not continued.
"""

import numpy as np
import pytest

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 10.0
GATE = 40.0


def blob(u: float, v: float, w: float = 20.0, h: float = 10.0) -> np.ndarray:
    """Return one blob row centred on ``(u, v)``."""
    row = np.zeros(1, BLOB_DTYPE)
    row['x0'], row['y0'], row['w'], row['h'] = u - (w - 1) / 2.0, v - (h - 1) / 2.0, w, h
    row['u'], row['v'] = u, v
    row['area'] = w * h
    return row


def track(frames: list, stitch_s: float) -> tuple[Tracker, list]:
    """Track blob lists at FPS; return the tracker and every finished history."""
    tracker = Tracker(None, measure_point='centroid', gate=GATE, meas_noise=0.5,
                      stitch_s=stitch_s)
    done = []
    for index, blobs in enumerate(frames):
        table = np.concatenate(blobs) if blobs else np.zeros(0, BLOB_DTYPE)
        tracker.update(table, index / FPS, index)
        done += tracker.pop_finished()
    return tracker, done + tracker.finish()


def fading(speed_px_frame: float = 6.0, gap: range = range(20, 32), frames: int = 50,
           second: tuple | None = None) -> list:
    """
    Return a vehicle at constant speed along +u, unseen in ``gap``.

    ``second = (du, dv, speed_factor)`` replaces the vehicle after the gap by
    another one offset by ``(du, dv)`` pixels from where the first would be
    and moving ``speed_factor`` times as fast (negative: the other way).
    """
    out = []
    for k in range(frames):
        if k in gap:
            out.append([])
            continue
        u, v = 20.0 + speed_px_frame * k, 100.0
        if second is not None and k > gap.stop - 1:
            du, dv, factor = second
            u = 20.0 + speed_px_frame * gap.stop + du + factor * speed_px_frame * (k - gap.stop)
            v += dv
        out.append([blob(u, v)])
    return out


def test_a_vehicle_unseen_for_a_second_is_one_vehicle_with_its_exact_speed():
    tracker, (hist,) = track(fading(), stitch_s=2.0)
    a = hist.arrays()
    assert tracker.n_stitched == 1 and hist.track_id == 1
    # Frames from both sides of the gap, none inside it.
    assert a['frame'].min() < 20 and a['frame'].max() == 49
    assert not np.isin(np.arange(25, 32), a['frame']).any()
    est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
    assert est.speed == pytest.approx(60.0, rel=1e-6)


def test_without_stitching_the_same_vehicle_is_two():
    tracker, histories = track(fading(), stitch_s=0.0)
    assert tracker.n_stitched == 0
    assert [h.track_id for h in histories] == [1, 2]


def test_a_lost_vehicle_is_reported_once_the_wait_is_over():
    # Gone for good after frame 19; its last record is the last coasting frame, 24
    # (max_coast_s 0.5 s), and it is reported at the first stamp more than
    # stitch_s = 1.95 s after that: 4.4 s, frame 44.
    frames = fading(gap=range(20, 60), frames=60)
    tracker = Tracker(None, measure_point='centroid', gate=GATE, meas_noise=0.5, stitch_s=1.95)
    reported_at = None
    for index, blobs in enumerate(frames):
        table = np.concatenate(blobs) if blobs else np.zeros(0, BLOB_DTYPE)
        tracker.update(table, index / FPS, index)
        if tracker.pop_finished() and reported_at is None:
            reported_at = index
    assert reported_at == 44


@pytest.mark.parametrize('second, why', [
    ((0.0, 0.6 * GATE, 1.0), 'the next lane'),
    ((0.0, 0.0, -1.0), 'the other way'),
    ((0.0, 0.0, 2.5), 'two and a half times as fast'),
    ((120.0, 0.0, 1.0), 'far ahead of where the lost one would be'),
])
def test_another_vehicle_does_not_continue_the_lost_one(second, why):
    tracker, histories = track(fading(second=second), stitch_s=2.0)
    assert tracker.n_stitched == 0, why
    assert len(histories) == 2, why


def test_the_wait_bounds_the_gap():
    # Unseen for 3 s: longer than stitch_s (2 s) after the coasting, so two vehicles.
    tracker, histories = track(fading(gap=range(20, 50), frames=70), stitch_s=2.0)
    assert tracker.n_stitched == 0 and len(histories) == 2
