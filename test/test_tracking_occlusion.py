"""Tracking through merges and a vehicle leaving the view: blob tables with exact truth."""

import numpy as np
from tracking_scenes import box_blob as blob

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 10.0


def run(frames, **kwargs):
    """Track a list of blob tables at FPS in image space; return the histories."""
    tracker = Tracker(None, measure_point='centroid', gate=40.0, meas_noise=0.5, **kwargs)
    for index, blobs in enumerate(frames):
        tracker.update(np.concatenate(blobs) if blobs else np.zeros(0, BLOB_DTYPE),
                       index / FPS, index)
    return tracker.finish()


def test_blob_left_behind_by_a_leaving_vehicle_is_not_measured():
    # A 20 px wide vehicle moves 5 px/frame toward the right border (160 px):
    # whole for frames 0-19, then clipped (frame 20), then only its rear stays
    # visible as an unclipped blob that grows slower (the front is gone).
    frames = [[blob(5 * i, 40, 20, 10)] for i in range(20)]
    frames.append([blob(100, 40, 60, 10, clipped=True)])
    frames += [[blob(101 + 2 * k, 40, 10, 10)] for k in range(5)]
    (hist,) = run(frames)
    a = hist.arrays()
    assert a['measured'][3:20].all()
    assert not a['measured'][20:].any()
    est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
    # Only the whole frames count: 5 px/frame * 10 fps = 50 px/s exactly.
    assert abs(est.speed - 50.0) < 1e-6


def test_clipped_entry_frames_do_not_make_the_vehicle_leave():
    # Entering from the left: clipped for the first frames, then whole.
    frames = [[blob(0, 40, 5 + 5 * i, 10, clipped=True)] for i in range(3)]
    frames += [[blob(5 * i, 40, 20, 10)] for i in range(3, 20)]
    (hist,) = run(frames)
    a = hist.arrays()
    assert not a['measured'][:3].any()
    assert a['measured'][3:].all()


def test_an_entering_blob_that_touches_the_border_again_does_not_make_it_leave():
    # Entering from the left at 3 px/frame: the blob leaves the border for
    # frames 3-9 (the flow fades at the border), touches it again for frames
    # 10-12 as large as before, and is whole from frame 13 on; it leaves at
    # the right border (160 px) from frame 54, shrinking.
    frames = []
    for i in range(64):
        x0 = -20 + 3 * i
        if i < 3 or 10 <= i < 13:
            frames.append([blob(0, 40, max(4, min(20, x0 + 20)), 10, clipped=True)])
        elif x0 + 20 > 160:
            frames.append([blob(x0, 40, 160 - x0, 10, clipped=True)])
        else:
            frames.append([blob(max(x0, 1), 40, 20, 10)])
    (hist,) = run(frames)
    a = hist.arrays()
    assert not a['measured'][[0, 1, 2, 10, 11, 12]].any()
    assert a['measured'][3:10].all()
    assert a['measured'][13:54].all()
    assert not a['measured'][54:].any()


def test_vehicles_hidden_in_a_merged_blob_longer_than_the_coast_time_keep_their_ids():
    # Two vehicles side by side, 30 px apart, 4 px/frame; for 15 frames
    # (1.5 s, three times max_coast_s) their blobs merge into one.
    frames = []
    for i in range(40):
        a, b = blob(4 * i, 10, 20, 10), blob(4 * i, 40, 20, 10)
        if 10 <= i < 25:
            frames.append([blob(4 * i, 10, 20, 40)])
        else:
            frames.append([a, b])
    hists = run(frames, max_coast_s=0.5)
    assert sorted(h.track_id for h in hists) == [1, 2]
    for hist in hists:
        a = hist.arrays()
        assert a['frame'][0] <= 3 and a['frame'][-1] == 39
        assert not a['measured'][(a['frame'] >= 10) & (a['frame'] < 25)].any()
        est = vehicle_speed(a['t'], a['x'], a['y'], a['measured'])
        assert abs(est.speed - 40.0) < 1e-6


def test_a_lost_vehicle_still_dies_after_the_coast_time():
    frames = [[blob(4 * i, 10, 20, 10)] for i in range(10)] + [[] for _ in range(10)]
    tracker = Tracker(None, measure_point='centroid', gate=40.0, max_coast_s=0.5)
    ended, ended_at = [], None
    for index, blobs in enumerate(frames):
        tracker.update(np.concatenate(blobs) if blobs else np.zeros(0, BLOB_DTYPE),
                       index / FPS, index)
        popped = tracker.pop_finished()
        if popped:
            ended_at = index
        ended += popped
    # Reported once it has coasted max_coast_s (5 frames) unseen; its history
    # ends at the last frame it was seen.
    assert len(ended) == 1 and ended_at == 9 + 6
    assert ended[0].frame[-1] == 9
