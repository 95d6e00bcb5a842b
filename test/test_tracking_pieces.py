"""Blobs inside one track's box: pieces of one vehicle are merged, two vehicles are not."""

import numpy as np
from tracking_scenes import box_blob

from vspeed_ros.core.tracking.tracking import pieces_of_one, Tracker


def test_pieces_of_one_links_boxes_within_a_quarter_of_the_smaller_size():
    # Sizes sqrt(40 * 25) = 31.6: a gap of 2 px links, 10 px (> 7.9) does not.
    boxes = np.array([[0, 0, 40, 25], [0, 27, 40, 52], [0, 62, 40, 87]], np.float64)
    assert pieces_of_one(boxes).tolist() == [0, 1]
    # Overlapping boxes are linked (gap 0); a chain links through its middle.
    chain = np.array([[0, 0, 40, 25], [0, 20, 40, 45], [0, 47, 40, 72]], np.float64)
    assert pieces_of_one(chain).tolist() == [0, 1, 2]
    # The largest group by box area wins, wherever it is in the list.
    apart = np.array([[0, 0, 10, 10], [100, 0, 140, 40]], np.float64)
    assert pieces_of_one(apart).tolist() == [1]
    assert pieces_of_one(np.zeros((0, 4))).tolist() == []


def run(frames):
    tracker = Tracker(None, min_hits=3)
    for i, blobs in enumerate(frames):
        tracker.update(np.concatenate(blobs), i / 30.0, i)
    return tracker


def test_two_vehicles_left_in_one_tracks_box_are_not_merged_again():
    # Two cars of one lane, 10 px apart, move down at 2 px/frame; for the
    # first 10 frames they are one blob (merged), then two. The track of the
    # merged blob has a box spanning both: the two blobs lie inside it, but
    # 10 px apart they are two vehicles, and each gets a track of its own.
    frames = []
    for i in range(40):
        y = 20.0 + 2.0 * i
        if i < 10:
            frames.append([box_blob(100, y, 40, 60)])
        else:
            frames.append([box_blob(100, y, 40, 25), box_blob(100, y + 35, 40, 25)])
    tracker = run(frames)
    assert tracker.n_split_frames == 0
    live = [t for t in tracker._tracks if t.confirmed]
    assert len(live) == 2
    last_y = sorted(t.box[1] for t in live)
    assert last_y == [20.0 + 2.0 * 39, 20.0 + 2.0 * 39 + 35]


def test_a_vehicle_split_by_a_narrow_gap_is_merged_back():
    # One car whose blob breaks into a top and a bottom part 2 px apart on
    # every other frame: one track, its box the whole car on every frame.
    frames = []
    for i in range(30):
        y = 20.0 + 2.0 * i
        if i >= 10 and i % 2:
            frames.append([box_blob(100, y, 40, 29), box_blob(100, y + 31, 40, 29)])
        else:
            frames.append([box_blob(100, y, 40, 60)])
    tracker = run(frames)
    assert tracker.n_split_frames == 10
    live = [t for t in tracker._tracks if t.confirmed]
    assert len(live) == 1
    hist = live[0].history
    assert len(hist) == 30 and all(b[3] == 60 for b in hist.boxes)
