"""Stamp checks: duplicate and backward stamps dropped and counted, jumps back reset."""

import math

import numpy as np
import pytest
from tracking_scenes import blob_frames, Car, road_camera

from vspeed_ros.core.intake.timebase import StampVerdict, Timebase
from vspeed_ros.core.pipeline.frame_pipeline import TrackingStep

PARAMS = {'tracking.measure_point': 'bottom_centre'}


def test_verdicts_and_counts():
    tb = Timebase(backward_reset_s=1.0)
    stamps = [0.0, 0.1, 0.1, 0.05, 0.2, float('nan'), 0.3, -5.0, -4.9]
    verdicts = [tb.check(s) for s in stamps]
    assert verdicts == [StampVerdict.OK, StampVerdict.OK, StampVerdict.DUPLICATE,
                        StampVerdict.BACKWARD, StampVerdict.OK, StampVerdict.INVALID,
                        StampVerdict.OK, StampVerdict.RESET, StampVerdict.OK]
    c = tb.counts
    assert (c.accepted, c.duplicate, c.backward, c.invalid, c.reset) == (6, 1, 1, 1, 1)
    assert c.dropped == 3
    assert tb.peek(-4.9) is StampVerdict.DUPLICATE     # peek changes nothing
    assert tb.counts.duplicate == 1


def test_bad_settings_raise():
    with pytest.raises(ValueError, match='backward_reset_s'):
        Timebase(backward_reset_s=-1.0)


def run_step(frames):
    step = TrackingStep(PARAMS, road_camera())
    outputs = [step.process(blobs, t, i) for i, (t, blobs) in enumerate(frames)]
    return step, outputs, step.finish()


def test_duplicate_and_backward_stamps_change_no_speed():
    car = Car(-2.0, 4.0, 90.0, 15.0)
    clean = blob_frames([car], 30.0, 60)
    step, _, (hist,) = run_step(clean)
    reference = step.vehicle_entry(hist)['speed_mps']
    broken = []
    for i, (t, blobs) in enumerate(clean):
        broken.append((t, blobs))
        if i % 7 == 3:
            broken.append((t, blobs))                       # duplicate frame
        if i % 11 == 5:
            broken.append((t - 0.02, blobs))                # reordered, backward
    step, outputs, finished = run_step(broken)
    assert [o is None for o in outputs].count(True) == step.timebase.counts.dropped
    assert step.timebase.counts.duplicate == 9 and step.timebase.counts.backward == 5
    (hist,) = finished
    entry = step.vehicle_entry(hist)
    assert entry['speed_mps'] == pytest.approx(reference, rel=1e-9)
    assert all(p['speed_mps'] is not None and math.isfinite(p['speed_mps'])
               and p['speed_mps'] >= 0 for p in entry['trajectory'])
    assert np.all(np.diff([p['t'] for p in entry['trajectory']]) > 0)


def test_jump_back_in_time_ends_every_track():
    car = Car(-2.0, 4.0, 90.0, 15.0)
    first = blob_frames([car], 30.0, 30)
    again = [(t + 100.0 - 200.0, b) for t, b in blob_frames([car], 30.0, 30)]
    step = TrackingStep(PARAMS, road_camera())
    for i, (t, blobs) in enumerate(first):
        step.process(blobs, t, i)
    assert step.pop_finished() == []
    step.process(again[0][1], again[0][0], 30)
    assert step.last_verdict is StampVerdict.RESET
    (ended,) = step.pop_finished()
    assert ended.track_id == 1 and len(ended) == 30
    for i, (t, blobs) in enumerate(again[1:], start=31):
        step.process(blobs, t, i)
    (second,) = step.finish()
    assert second.track_id == 2
    assert step.vehicle_entry(second)['speed_mps'] == pytest.approx(15.0, rel=0.01)
