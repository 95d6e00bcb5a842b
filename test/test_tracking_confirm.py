"""When a track gets its id: a whole blob seen, travel of its own, gaps of a far vehicle."""

import numpy as np
import pytest
from tracking_scenes import box_blob as blob

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.tracking.tracking import Tracker

FPS = 10.0


def run(frames, **kwargs):
    """Track blob tables at FPS in image space; return the ids per frame and the histories."""
    tracker = Tracker(None, measure_point='centroid', gate=40.0, meas_noise=0.5, **kwargs)
    ids = []
    for index, blobs in enumerate(frames):
        table = tracker.update(np.concatenate(blobs) if blobs else np.zeros(0, BLOB_DTYPE),
                               index / FPS, index)
        ids.append(sorted(int(i) for i in table['id']))
    return ids, tracker.finish()


def test_a_still_blob_never_gets_an_id_but_a_moving_one_does():
    # A flickering sign holds still at x = 100 for 40 frames; a 20 px vehicle
    # moves 2 px/frame. With confirm_travel 0.5 the vehicle gets its id once it
    # is 10 px (half its 20 px footprint) from where it started: frame 5.
    frames = [[blob(100, 80, 20, 20), blob(2 * i, 20, 20, 20)] for i in range(40)]
    ids, histories = run(frames, confirm_travel=0.5)
    assert [len(frame_ids) for frame_ids in ids[:5]] == [0] * 5
    assert all(frame_ids == [1] for frame_ids in ids[5:])
    (vehicle,) = histories
    # The id covers the whole track: the frames before it was given too.
    assert vehicle.frame[0] == 0 and len(vehicle) == 40
    assert vehicle.u[0] == pytest.approx(9.5)
    # Off (the default), both get ids after min_hits frames.
    ids, histories = run(frames)
    assert ids[2] == [1, 2] and len(histories) == 2


def test_a_vehicle_only_ever_seen_cut_by_the_border_gets_no_id():
    # Blob 1 runs along the top border, always clipped; blob 2 enters from the
    # left clipped for 4 frames, then is whole.
    frames = [[blob(3 * i, 0, 20, 8, clipped=True),
               blob(0 if i < 4 else 3 * i - 12, 60, 20 if i >= 4 else 8 + 3 * i, 20,
                    clipped=i < 4)] for i in range(30)]
    ids, histories = run(frames, confirm_whole=True)
    assert all(not frame_ids for frame_ids in ids[:4])
    assert all(frame_ids == [1] for frame_ids in ids[4:])
    (entering,) = histories
    assert entering.frame[0] == 0 and entering.v[0] == pytest.approx(69.5)
    # Only whole frames are measured.
    assert not any(entering.measured[:4]) and all(entering.measured[4:])


def test_a_far_vehicle_whose_blob_flickers_keeps_its_start():
    # A slow far vehicle, 0.5 px/frame with a 10 px footprint: it needs 10
    # frames to travel half of it. Its blob is missing every fourth frame; the
    # waiting track coasts through the gaps (not measured there) instead of
    # starting again, so it gets its id when it has moved 5 px.
    frames = [[] if i % 4 == 3 else [blob(50 + 0.5 * i, 30, 10, 10)] for i in range(40)]
    ids, histories = run(frames, confirm_travel=0.5)
    first = next(k for k, frame_ids in enumerate(ids) if frame_ids)
    assert first == 10
    (vehicle,) = histories
    # Frame 39 has no blob: the history ends at frame 38, where it was last seen.
    assert vehicle.frame[0] == 0 and vehicle.frame[-1] == 38 and len(vehicle) == 39
    assert [vehicle.measured[k] for k in (3, 7, 11)] == [False] * 3


def test_travel_counts_from_the_first_whole_blob():
    # The parking clip's false tracks: noise along the top border makes a
    # clipped band that grows from the corner (its centroid runs 3 px/frame
    # as it grows, though nothing travels), then leaves a small still piece
    # just clear of the border, whole. Measured from the band's first
    # centroid the piece is 27 px away, over half its 10 px footprint; from
    # where it was first whole it never moves: no id.
    band = [[blob(0, 0, 20 + 6 * i, 8, clipped=True)] for i in range(8)]
    piece = [[blob(30, 10, 10, 10)] for _ in range(22)]
    ids, histories = run(band + piece, confirm_whole=True, confirm_travel=0.5)
    assert all(not frame_ids for frame_ids in ids) and not histories


def test_an_entering_vehicle_travels_from_where_it_is_first_whole():
    # Clipped for 4 frames as it enters from the left, then whole, 20 px,
    # 3 px/frame: first whole at frame 4 (u = 9.5), half its footprint
    # (10 px) from there at frame 8 (u = 21.5; frame 7 is 9 px). From its
    # first clipped centroid (u = 3.5) it would be frame 6.
    frames = [[blob(0 if i < 4 else 3 * i - 12, 60, 20 if i >= 4 else 8 + 3 * i, 20,
                    clipped=i < 4)] for i in range(30)]
    ids, histories = run(frames, confirm_whole=True, confirm_travel=0.5)
    assert not any(ids[:8]) and all(frame_ids == [1] for frame_ids in ids[8:])
    (entering,) = histories
    # The id covers the frames before it, the clipped ones too.
    assert entering.frame[0] == 0 and len(entering) == 30
