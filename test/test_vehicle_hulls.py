"""Vehicle hulls on known answers: vehicles abreast are cut apart, one vehicle's pieces are not."""

import cv2
import numpy as np
import pytest
from vspeed_ros.core.motion.vehicle_hulls import apply_cuts, LASTING_FRAMES, MEMORY_FRAMES, \
    profile_cut, vehicle_hulls

H, W = 120, 200


def _scene(rects: list[tuple[int, int, int, int]], flow_uv: tuple[float, float],
           bridge: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return marks (the rectangles), one region over them all and a uniform flow."""
    marks = np.zeros((H, W), np.uint8)
    for x, y, w, h in rects:
        marks[y:y + h, x:x + w] = 255
    # One region: the rectangles' common bounding box when bridged (the foreground
    # of two touching vehicles, or the closing's join), else the marks themselves.
    regions = marks.copy()
    if bridge:
        xs = [x for x, _, _, _ in rects] + [x + w for x, _, w, _ in rects]
        ys = [y for _, y, _, _ in rects] + [y + h for _, y, _, h in rects]
        regions[min(ys):max(ys), min(xs):max(xs)] = 255
    flow = np.zeros((H, W, 2), np.float32)
    flow[..., 0], flow[..., 1] = flow_uv
    return marks, regions, flow


def _shapes(marks: np.ndarray, regions: np.ndarray, flow: np.ndarray) -> list[tuple]:
    """Run the hulls, a 5x5 closing as the evidence's filters do, the cuts; return the boxes."""
    mask, cuts = vehicle_hulls(marks, regions, flow)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    mask = apply_cuts(mask, cuts, margin=8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return sorted(tuple(int(a) for a in stats[k, :4]) for k in range(1, count))


def test_the_profile_is_cut_at_the_valley_between_two_vehicles():
    rng = np.random.default_rng(0)
    two = np.concatenate([rng.uniform(0, 30, 600), rng.uniform(40, 70, 500)])
    assert 30 <= profile_cut(two) <= 40
    # One vehicle, and one with a speck beside it (under a fifth of the marks).
    assert profile_cut(rng.uniform(0, 60, 1000)) is None
    assert profile_cut(np.concatenate([rng.uniform(0, 60, 1000), rng.uniform(70, 75, 50)])) is None


@pytest.mark.parametrize('flow_uv', [(2.0, 0.0), (-3.0, 0.0)])
def test_two_vehicles_abreast_in_one_region_give_two_shapes(flow_uv):
    # Motion along u; the vehicles 8 px apart across it (rows), joined in one region.
    rects = [(60, 20, 50, 30), (60, 58, 50, 30)]
    shapes = _shapes(*_scene(rects, flow_uv))
    assert len(shapes) == 2
    for (x, y, w, h), (sx, sy, sw, sh) in zip(rects, shapes):
        assert (sx, sw) == (x, w)
        assert y - 1 <= sy and sy + sh <= y + h + 1 and sh >= h - 2


def test_three_vehicles_abreast_give_three_shapes():
    rects = [(40, 6, 60, 30), (40, 44, 60, 30), (40, 82, 60, 30)]
    assert len(_shapes(*_scene(rects, (2.5, 0.2)))) == 3


def test_one_vehicles_front_and_back_edges_stay_one_shape():
    # A slow uniform vehicle: strong flow only at its front and back edges,
    # which lie apart along the motion, not across it.
    rects = [(40, 40, 8, 40), (132, 40, 8, 40)]
    shapes = _shapes(*_scene(rects, (1.0, 0.0)))
    assert shapes == [(40, 40, 100, 40)]


def test_a_diagonal_motion_cuts_along_its_own_normal():
    # Two vehicles abreast on a road at 45 degrees in the image: their marks
    # overlap in both u and v, and lie apart only across the motion.
    marks = np.zeros((H, W), np.uint8)
    for offset in (0, 36):
        pts = np.array([[40 + offset, 20], [100 + offset, 80], [90 + offset, 90],
                        [30 + offset, 30]], np.int32)
        cv2.fillConvexPoly(marks, pts, 255)
    regions = cv2.dilate(marks, np.ones((9, 9), np.uint8))
    flow = np.zeros((H, W, 2), np.float32)
    flow[...] = (2.0, 2.0)
    assert cv2.connectedComponents(regions)[0] - 1 == 1
    assert len(_shapes(marks, regions, flow)) == 2


def test_one_vehicles_roof_and_wheel_lines_stay_one_shape():
    # Strong flow at a car's roof line and at its wheels, apart across the
    # motion, with its uniform body between them: foreground, not road.
    rects = [(40, 20, 90, 10), (40, 70, 90, 10)]
    marks, regions, flow = _scene(rects, (2.0, 0.0))
    body = np.zeros_like(marks)
    body[20:80, 40:130] = 255
    mask, cuts = vehicle_hulls(marks, regions, flow, body=body)
    assert cuts == []
    # Without the body, the two lines read as two vehicles abreast.
    assert len(vehicle_hulls(marks, regions, flow)[1]) == 1
    # Two vehicles abreast with road between them: cut, body or not.
    body[40:60] = 0
    assert len(vehicle_hulls(marks, regions, flow, body=body)[1]) == 1


def test_a_cut_is_made_only_once_it_lasts():
    # Vehicles abreast stay abreast; a gap inside one vehicle comes and goes.
    marks, regions, flow = _scene([(60, 20, 50, 30), (60, 58, 50, 30)], (2.0, 0.0))
    history: list = []
    for frame in range(LASTING_FRAMES + 2):
        mask, cuts = vehicle_hulls(marks, regions, flow, history=history)
        # Until then the region's one hull, as without the cut.
        assert bool(cuts) == (frame >= LASTING_FRAMES - 1), frame
        if not cuts:
            assert mask[52, 80] == 255
        assert len(history) <= MEMORY_FRAMES
    # One frame without the pair (its valley flickered) keeps the cut: it was
    # proposed on LASTING_FRAMES - 1 of the MEMORY_FRAMES frames remembered.
    vehicle_hulls(np.zeros_like(marks), regions, flow, history=history)
    assert len(vehicle_hulls(marks, regions, flow, history=history)[1]) == 1
    # Frames without it break the run: it starts again.
    for _ in range(MEMORY_FRAMES - LASTING_FRAMES + 2):
        vehicle_hulls(np.zeros_like(marks), regions, flow, history=history)
    assert vehicle_hulls(marks, regions, flow, history=history)[1] == []
