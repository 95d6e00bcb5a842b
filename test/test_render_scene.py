"""Tests of the synthetic scene renderer: determinism, truth, geometry."""

import cv2
import numpy as np
import pytest
from vspeed_ros.core.render import load_preset, render_scene, scene_camera, scene_from_dict
from vspeed_ros.core.render.presets import PRESETS, TABLE1_CMPS, TABLE2_CMPS
from vspeed_ros.core.render.scene import load_scene, save_scene
from vspeed_ros.core.render.truth import TruthRecorder
from vspeed_ros.core.render.vehicles import travelled


def _small_scene(**changes: object) -> dict:
    """
    Return a small 160x120 two-lane scene dict with two cars.

    Parameters
    ----------
    **changes
        Top-level keys to replace.

    Returns
    -------
    dict
        Scene dict.

    """
    scene = {
        'name': 'small', 'width': 160, 'height': 120, 'fps': 20.0, 'frames': 12, 'seed': 7,
        'supersample': 3,
        'camera': {'position': [0.0, -22.0, 12.0], 'target': [0.0, 0.0, 0.0],
                   'focal_px': 160.0},
        'road': {'x_range': [-60.0, 60.0], 'texel': 0.05},
        'vehicles': [
            {'id': 1, 'speed_kmh': 54.0, 'x0': -6.0, 'direction': 'forward'},
            {'id': 2, 'speed_kmh': 36.0, 'x0': 6.0, 'direction': 'backward', 'kind': 'van'},
        ],
    }
    scene.update(changes)
    return scene


def test_same_seed_gives_identical_bytes() -> None:
    scene = scene_from_dict(_small_scene(effects={'noise_std': 4.0, 'shake_px': 0.5,
                                                  'brightness_drift': 0.1}))
    first = [f.image.tobytes() for f, _ in render_scene(scene, 4)]
    second = [f.image.tobytes() for f, _ in render_scene(scene, 4)]
    assert first == second
    # A frame rendered alone equals the same frame rendered in sequence.
    (alone, _), = list(render_scene(scene, [3]))
    assert alone.image.tobytes() == first[3]
    other = scene.with_overrides(seed=8)
    assert [f.image.tobytes() for f, _ in render_scene(other, 4)] != first


def test_frame_stamps_and_indices() -> None:
    scene = scene_from_dict(_small_scene())
    frames = [f for f, _ in render_scene(scene)]
    assert [f.index for f in frames] == list(range(12))
    assert [f.stamp for f in frames] == pytest.approx([k / 20.0 for k in range(12)])
    assert frames[0].image.shape == (120, 160, 3) and frames[0].image.dtype == np.uint8


def test_truth_positions_and_speeds_follow_the_scene() -> None:
    scene = scene_from_dict(_small_scene())
    for frame, truth in render_scene(scene):
        t = frame.stamp
        by_id = {v.id: v for v in truth.vehicles}
        assert by_id[1].x == pytest.approx(-6.0 + 15.0 * t)
        assert by_id[2].x == pytest.approx(6.0 - 10.0 * t)
        assert by_id[1].y == pytest.approx(-1.75) and by_id[2].y == pytest.approx(1.75)
        assert by_id[1].speed_mps == pytest.approx(15.0)
        assert by_id[2].speed_mps == pytest.approx(10.0)


def test_acceleration_and_stopping() -> None:
    scene = scene_from_dict(_small_scene(vehicles=[
        {'id': 1, 'speed_mps': 10.0, 'x0': 0.0, 'accel_mps2': -5.0}]))
    vehicle = scene.vehicles[0]
    # d = v0 t + a t^2 / 2 until v = 0 at t = 2 s (d = 10 m), then at rest.
    assert travelled(vehicle, 1.0) == pytest.approx((7.5, 5.0))
    assert travelled(vehicle, 2.0) == pytest.approx((10.0, 0.0))
    assert travelled(vehicle, 5.0) == pytest.approx((10.0, 0.0))


def test_projected_ground_point_lies_in_rendered_vehicle_region() -> None:
    scene = scene_from_dict(_small_scene(frames=6))
    empty = scene.with_overrides(vehicles=())
    (background, _), = list(render_scene(empty, [0]))
    base = background.image.astype(np.int16)
    checked = 0
    for frame, truth in render_scene(scene):
        changed = np.abs(frame.image.astype(np.int16) - base).max(axis=2) > 4
        for vehicle in truth.vehicles:
            if not vehicle.fully_visible:
                continue
            u, v = (int(round(c)) for c in vehicle.ground_uv)
            assert changed[v, u], f'vehicle {vehicle.id} ground point not in its region'
            x0, y0, w, h = vehicle.bbox
            rows, cols = np.nonzero(changed[int(y0):int(y0 + h) + 1, int(x0):int(x0 + w) + 1])
            assert rows.size > 0.5 * w * h * 0.5
            checked += 1
    assert checked >= 10


def test_ground_point_inside_frame_difference_region() -> None:
    scene = scene_from_dict(_small_scene(frames=6))
    frames = list(render_scene(scene))
    for (a, truth_a), (b, truth_b) in zip(frames[:-1], frames[1:]):
        diff = np.abs(b.image.astype(np.int16) - a.image.astype(np.int16)).max(axis=2) > 4
        before = {v.id: v for v in truth_a.vehicles}
        for vehicle in truth_b.vehicles:
            # The vehicle's moving region: changed pixels within its two image boxes.
            x0a, y0a, wa, ha = before[vehicle.id].bbox
            x0b, y0b, wb, hb = vehicle.bbox
            x0, y0 = int(min(x0a, x0b)), int(min(y0a, y0b))
            x1, y1 = int(max(x0a + wa, x0b + wb)) + 1, int(max(y0a + ha, y0b + hb)) + 1
            ys, xs = np.nonzero(diff[y0:y1 + 1, x0:x1 + 1])
            assert xs.size > 20, f'vehicle {vehicle.id}: no motion in its image box'
            hull = cv2.convexHull(np.column_stack([xs + x0, ys + y0]).astype(np.float32))
            inside = cv2.pointPolygonTest(hull, vehicle.ground_uv, True)
            assert inside > 0.0, f'vehicle {vehicle.id}: ground point outside its motion'


def test_visibility_entering_and_occlusion() -> None:
    # Car 2 drives in the near lane just in front of car 1 (far lane) at the same x.
    scene = scene_from_dict(_small_scene(frames=1, road={'lanes_forward': 2,
                                                         'lanes_backward': 0},
                                         vehicles=[
        {'id': 1, 'speed_mps': 0.0, 'x0': 0.0, 'lane': 1},
        {'id': 2, 'speed_mps': 0.0, 'x0': 0.0, 'lane': 0, 'kind': 'truck'},
        {'id': 3, 'speed_mps': 0.0, 'x0': -12.0, 'lane': 0}]))
    (_, truth), = list(render_scene(scene))
    by_id = {v.id: v for v in truth.vehicles}
    assert by_id[1].inside_fraction == pytest.approx(1.0)
    assert by_id[1].visible_fraction < 0.5
    assert by_id[2].visible_fraction == pytest.approx(by_id[2].inside_fraction, abs=0.05)
    assert 0.0 < by_id[3].inside_fraction < 1.0 and not by_id[3].fully_visible


def test_recorder_summary_speed_and_heading() -> None:
    scene = scene_from_dict(_small_scene())
    recorder = TruthRecorder(scene)
    for _, truth in render_scene(scene):
        recorder.add(truth)
    summary = {s['id']: s for s in recorder.vehicle_summary()}
    assert summary[1]['speed_kmh'] == pytest.approx(54.0)
    assert summary[2]['speed_kmh'] == pytest.approx(36.0)
    assert summary[1]['heading_deg'] == 0.0 and summary[2]['heading_deg'] == 180.0
    assert summary[1]['n_full_frames'] > 0


def test_distortion_preset_ground_points_project_consistently() -> None:
    scene = load_preset('urban')
    camera = scene_camera(scene)
    x, y = np.array([5.0, 20.0, 40.0]), np.array([-1.65, 1.65, 0.0])
    u, v = camera.road_to_image(x, y)
    back_x, back_y = camera.image_to_road(u, v)
    np.testing.assert_allclose(back_x, x, atol=1e-6)
    np.testing.assert_allclose(back_y, y, atol=1e-6)


def test_every_preset_is_valid_and_replicas_hold_the_tables() -> None:
    for name in PRESETS:
        scene = load_preset(name)
        assert scene.frames > 0 and scene.vehicles
    single = load_preset('replica_single')
    assert (single.width, single.height, single.fps) == (160, 120, 15.0)
    assert [round(v.speed_mps * 100, 4) for v in single.vehicles] == list(TABLE1_CMPS)
    pair = load_preset('replica_pair')
    speeds = [round(v.speed_mps * 100, 4) for v in pair.vehicles]
    assert speeds == [s for p in TABLE2_CMPS for s in p]
    highway = load_preset('highway')
    kmh = [v.speed_mps * 3.6 for v in highway.vehicles]
    assert min(kmh) >= 60 - 1e-9 and max(kmh) <= 130 + 1e-9
    assert {v.direction for v in highway.vehicles} == {'forward', 'backward'}
    assert (load_preset('hd').width, load_preset('urban').fps) == (1280, 25.0)


def test_scene_yaml_round_trip(tmp_path: object) -> None:
    scene = load_preset('demo')
    path = tmp_path / 'scene.yaml'
    save_scene(scene, path)
    assert load_scene(path) == scene


@pytest.mark.parametrize('change, message', [
    ({'width': 0}, 'width'),
    ({'camera': {'focal_px': -1.0}}, 'camera.focal_px'),
    ({'camera': {'colour': 1}}, 'unknown key'),
    ({'road': {'lanes_forward': 0, 'lanes_backward': 0}}, 'at least one lane'),
    ({'vehicles': [{'id': 1, 'speed_mps': 1.0, 'x0': 0.0, 'lane': 3}]}, 'no lane 3'),
    ({'vehicles': [{'id': 1, 'speed_mps': 1.0}]}, "missing required key 'x0'"),
    ({'vehicles': [{'id': 1, 'speed_mps': 1.0, 'x0': 0.0},
                   {'id': 1, 'speed_mps': 2.0, 'x0': 5.0}]}, 'unique'),
    ({'effects': {'jpeg_quality': 0}}, 'effects.jpeg_quality'),
    ({'sun': {'elevation_deg': 0.0}}, 'sun.elevation_deg'),
])
def test_bad_scenes_are_refused_with_the_key_named(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        scene_from_dict(_small_scene(**change))


def test_bad_frame_request_is_refused() -> None:
    with pytest.raises(ValueError, match='frames'):
        render_scene(scene_from_dict(_small_scene()), -1)
    with pytest.raises(ValueError, match='unknown preset'):
        load_preset('nope')


def test_motion_blur_and_jpeg_change_the_image_but_not_the_truth() -> None:
    plain = scene_from_dict(_small_scene(frames=3))
    blurred = scene_from_dict(_small_scene(frames=3, effects={'motion_blur': 4, 'shutter': 1.0,
                                                              'jpeg_quality': 80}))
    (a, ta), = list(render_scene(plain, [2]))
    (b, tb), = list(render_scene(blurred, [2]))
    assert ta == tb
    assert np.abs(a.image.astype(int) - b.image.astype(int)).max() > 20
