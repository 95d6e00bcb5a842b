"""Disturbances of a real camera in the simulator, each checked on a known answer."""

import cv2
import numpy as np
import pytest
from vspeed_ros.core.render.presets import load_preset, ROBUST_PRESETS
from vspeed_ros.core.render.rasterize import (
    draw_region, draw_vehicles, render_background)
from vspeed_ros.core.render.render import SceneRenderer
from vspeed_ros.core.render.scene import scene_from_dict, VEHICLE_SIZES
from vspeed_ros.core.render.textures import road_texture
from vspeed_ros.core.render.vehicles import vehicle_boxes


def _scene(**changes: object) -> dict:
    """
    Return a small scene dict: a camera looking across a two-lane road.

    Parameters
    ----------
    **changes
        Top-level keys to replace.

    Returns
    -------
    dict
        Scene dict.

    """
    base = {
        'name': 'disturbed', 'width': 160, 'height': 120, 'fps': 20.0, 'frames': 40,
        'seed': 3, 'supersample': 2,
        'camera': {'position': [0.0, -10.0, 5.0], 'target': [20.0, 5.0, 0.0],
                   'focal_px': 120.0},
        'road': {'x_range': [-40.0, 80.0], 'roadside': 12.0, 'texel': 0.05},
        'vehicles': [{'id': 1, 'speed_kmh': 50.0, 'x0': 5.0}],
    }
    base.update(changes)
    return base


def _frames(scene: object, indices: list) -> list:
    """
    Render frames of a scene.

    Parameters
    ----------
    scene : Scene
        The scene.
    indices : list of int
        Frame indices.

    Returns
    -------
    list of tuple
        ``(image, truth)`` per index.

    """
    renderer = SceneRenderer(scene)
    out = []
    for k in indices:
        frame, truth = renderer.render_frame(k)
        out.append((frame.image, truth))
    return out


def test_correlated_shake_has_the_requested_std_and_lag1_correlation() -> None:
    sigma, corr_s, fps = 0.4, 0.5, 30.0
    scene = scene_from_dict(_scene(fps=fps, effects={'shake_px': sigma,
                                                     'shake_corr_s': corr_s}))
    renderer = SceneRenderer(scene)
    n = 30000
    shakes = np.array([renderer.shake_at(k) for k in range(n)])
    r = np.exp(-1.0 / (fps * corr_s))
    for axis in range(2):
        s = shakes[:, axis]
        assert abs(s.std() - sigma) < 0.1 * sigma
        lag1 = np.corrcoef(s[:-1], s[1:])[0, 1]
        assert abs(lag1 - r) < 0.02
    # Increments are small (sub-pixel steps): std sigma sqrt(2 (1 - r)).
    steps = np.diff(shakes, axis=0).std()
    assert abs(steps - sigma * np.sqrt(2.0 * (1.0 - r))) < 0.1 * sigma * np.sqrt(2 * (1 - r))
    # A frame's shake does not depend on what was asked before (block boundaries).
    assert SceneRenderer(scene).shake_at(2500) == renderer.shake_at(2500)
    # The independent shake (the default) stays uncorrelated.
    iid = SceneRenderer(scene_from_dict(_scene(effects={'shake_px': sigma})))
    s = np.array([iid.shake_at(k)[0] for k in range(4000)])
    assert abs(np.corrcoef(s[:-1], s[1:])[0, 1]) < 0.06


def test_truth_boxes_and_image_move_by_the_correlated_shake() -> None:
    still = scene_from_dict(_scene())
    shaken = scene_from_dict(_scene(effects={'shake_px': 0.8, 'shake_corr_s': 0.3}))
    renderer = SceneRenderer(shaken)
    (a, ta), = _frames(still, [7])
    frame, tb = renderer.render_frame(7)
    du, dv = renderer.shake_at(7)
    assert tb.shake_px == pytest.approx((du, dv))
    assert abs(du) + abs(dv) > 0.05
    va, vb = ta.vehicles[0], tb.vehicles[0]
    assert vb.bbox[0] == pytest.approx(va.bbox[0] + du, abs=1e-3)
    assert vb.bbox[1] == pytest.approx(va.bbox[1] + dv, abs=1e-3)
    assert vb.centroid_uv == pytest.approx((va.centroid_uv[0] + du, va.centroid_uv[1] + dv),
                                           abs=1e-3)
    assert vb.ground_uv == pytest.approx((va.ground_uv[0] + du, va.ground_uv[1] + dv),
                                         abs=1e-6)
    # The image moved by the same translation (phase correlation of the frames).
    gray = [cv2.cvtColor(x, cv2.COLOR_BGR2GRAY).astype(np.float32) for x in (a, frame.image)]
    (mu, mv), _ = cv2.phaseCorrelate(gray[0], gray[1])
    assert (mu, mv) == pytest.approx((du, dv), abs=0.1)


def _vegetation_scene(sway_px: float) -> object:
    """
    Build an empty scene with a tree line and bushes across the road.

    Parameters
    ----------
    sway_px : float
        Sway amplitude (0: still).

    Returns
    -------
    Scene
        The scene.

    """
    return scene_from_dict(_scene(vehicles=[], vegetation={
        'sides': ['backward'], 'offset_m': 1.0, 'depth_m': 4.0, 'height_m': 8.0,
        'sway_px': sway_px, 'sway_hz': 1.0, 'sway_scale_px': 400.0}))


def test_vegetation_sways_by_the_requested_amplitude_and_the_road_stays_still() -> None:
    amplitude = 1.5
    moving = _vegetation_scene(amplitude)
    renderer = SceneRenderer(moving)
    env = renderer.environment
    still_image = SceneRenderer(_vegetation_scene(0.0)).render_frame(0)[0].image
    # The largest displacement over one period (1 s, 20 frames) is the amplitude.
    peaks = [np.hypot(*env.sway_displacement(k / moving.fps)[:2]).max() for k in range(20)]
    assert max(peaks) == pytest.approx(amplitude, abs=0.05)
    assert max(peaks) <= amplitude + 1e-4
    # A window inside the tree line: its measured shift is the displacement.
    cover = cv2.erode((env.foliage_image >= 0.999).astype(np.uint8), np.ones((33, 33)),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0)
    rows, cols = np.nonzero(cover)
    assert rows.size, 'no window fully inside the foliage'
    cv_, cu = int(rows[rows.size // 2]), int(cols[rows.size // 2])
    window = (slice(cv_ - 16, cv_ + 16), slice(cu - 16, cu + 16))
    gray_still = cv2.cvtColor(still_image, cv2.COLOR_BGR2GRAY).astype(np.float32)[window]
    road = np.zeros(still_image.shape[:2], bool)
    near = cv2.dilate((env.foliage_image > 0).astype(np.uint8), np.ones((7, 7))) > 0
    road[:] = ~near & (env.sky_image == 0)
    shifts = []
    for k in range(20):
        image = renderer.render_frame(k)[0].image
        # Away from the foliage nothing moves: the same bytes as the still scene.
        np.testing.assert_array_equal(image[road], still_image[road])
        dx, dy, (x0, y0, _, _) = env.sway_displacement(k / moving.fps)
        expected = (dx[cv_ - y0, cu - x0], dy[cv_ - y0, cu - x0])
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32)[window]
        (mu, mv), _ = cv2.phaseCorrelate(gray_still, gray)
        assert (mu, mv) == pytest.approx(expected, abs=0.3)
        shifts.append(np.hypot(mu, mv))
    assert max(shifts) == pytest.approx(amplitude, abs=0.3)
    # The foliage does move between two frames.
    a, b = (renderer.render_frame(k)[0].image for k in (0, 5))
    assert np.abs(a.astype(int) - b.astype(int))[env.foliage_image > 0.5].mean() > 3.0


def test_with_everything_off_frames_equal_the_plain_render() -> None:
    plain = scene_from_dict(_scene(effects={'shake_px': 0.5}))
    off = scene_from_dict(_scene(
        effects={'shake_px': 0.5, 'shake_corr_s': 0.0},
        sky={'zenith': None, 'clouds': 0}, cloud_shadow={'strength': 0.0},
        vegetation={'sides': [], 'sway_px': 2.0}))
    renderer = SceneRenderer(plain)
    assert renderer.environment is None and SceneRenderer(off).environment is None
    for (a, ta), (b, tb) in zip(_frames(plain, [0, 3, 9]), _frames(off, [0, 3, 9])):
        np.testing.assert_array_equal(a, b)
        assert ta == tb
    # The shake is the old independent draw from the frame's generator.
    for k in (0, 3, 9):
        du, dv = np.random.default_rng([plain.seed, k]).normal(0.0, 0.5, size=2)
        assert renderer.shake_at(k) == (du, dv)
    # An unshaken frame is the old pipeline: background once, vehicles in their region.
    scene = scene_from_dict(_scene())
    (image, _), = _frames(scene, [4])
    r = SceneRenderer(scene)
    S = scene.supersample
    background = render_background(r.camera, scene.road, road_texture(scene.road, scene.seed), S)
    expected = cv2.resize(background, (scene.width, scene.height), interpolation=cv2.INTER_AREA)
    projected = r.project(4 / scene.fps)
    x0, y0, x1, y1 = draw_region(projected, S, background.shape[:2])
    canvas = background[y0:y1, x0:x1].copy()
    draw_vehicles(canvas, projected, S, (x0, y0), scene.sun.shadow)
    expected[y0 // S:y1 // S, x0 // S:x1 // S] = cv2.resize(
        canvas, ((x1 - x0) // S, (y1 - y0) // S), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(image, expected)


def test_a_motorbike_has_its_size() -> None:
    assert VEHICLE_SIZES['motorbike'] == (2.1, 0.8, 1.4)
    scene = scene_from_dict(_scene(vehicles=[{'id': 1, 'speed_kmh': 40.0, 'x0': 8.0,
                                              'kind': 'motorbike'}], sun={'shadow': 0.0}))
    bike = scene.vehicles[0]
    assert bike.size == (2.1, 0.8, 1.4)
    boxes = vehicle_boxes(bike)
    lo = np.min([b.lo for b in boxes], axis=0)
    hi = np.max([b.hi for b in boxes], axis=0)
    np.testing.assert_allclose(hi - lo, bike.size)
    np.testing.assert_allclose(lo, (-1.05, -0.4, 0.0))
    # Its silhouette in the truth lies in the projection of its 2.1 x 0.8 x 1.4 m
    # box and fills most of it; the pixels it changes lie there too.
    renderer = SceneRenderer(scene)
    frame, truth = renderer.render_frame(0)
    state = truth.vehicles[0]
    corners = np.array([[state.x + sx * 1.05, state.y + sy * 0.4, z]
                        for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, 1.4)])
    uv = renderer.camera.project(corners)
    x, y, w, h = state.bbox
    assert x >= uv[:, 0].min() - 1e-6 and x + w <= uv[:, 0].max() + 1e-6
    assert y >= uv[:, 1].min() - 1e-6 and y + h <= uv[:, 1].max() + 1e-6
    assert w > 0.8 * np.ptp(uv[:, 0]) and h > 0.8 * np.ptp(uv[:, 1])
    empty = scene_from_dict(_scene(vehicles=[], sun={'shadow': 0.0}))
    empty = SceneRenderer(empty).render_frame(0)[0].image
    changed = np.nonzero(np.abs(frame.image.astype(int) - empty).max(axis=2) > 0)
    assert changed[0].size > 0
    assert changed[1].min() >= np.floor(uv[:, 0].min()) - 1
    assert changed[1].max() <= np.ceil(uv[:, 0].max()) + 1


def test_cloud_shadow_darkens_the_road_by_its_strength_and_clouds_drift_in_the_sky() -> None:
    strength = 0.4
    sky = {'zenith': [230, 170, 120], 'clouds': 4, 'cloud_size_px': 15.0,
           'cloud_speed_px_s': 40.0}
    plain = scene_from_dict(_scene(vehicles=[], sky=sky))
    shadowed = scene_from_dict(_scene(vehicles=[], sky=sky, cloud_shadow={
        'strength': strength, 'radius_m': 6.0, 'softness': 0.5, 'start': [20.0, 0.0],
        'velocity': [0.0, 0.0]}))
    renderer = SceneRenderer(shadowed)
    u, v = renderer.camera.road_to_image(20.0, 0.0)
    u, v = int(round(float(u))), int(round(float(v)))
    (a, _), = _frames(plain, [0])
    b = renderer.render_frame(0)[0].image
    ratio = b[v - 1:v + 2, u - 1:u + 2].astype(float).sum() / a[v - 1:v + 2, u - 1:u + 2].sum()
    assert ratio == pytest.approx(1.0 - strength, abs=0.01)
    sky_pixels = renderer.environment.sky_image == 1.0
    assert sky_pixels.any()
    np.testing.assert_array_equal(a[sky_pixels], b[sky_pixels])
    # Clouds move in the sky; the road does not change.
    c = SceneRenderer(plain).render_frame(10)[0].image
    assert np.abs(a.astype(int) - c.astype(int))[sky_pixels].max() > 5
    ground = renderer.environment.sky_image == 0.0
    np.testing.assert_array_equal(a[ground], c[ground])


@pytest.mark.parametrize('change, message', [
    ({'effects': {'shake_corr_s': -1.0}}, 'effects.shake_corr_s'),
    ({'sky': {'zenith': [300, 0, 0]}}, 'sky.zenith'),
    ({'sky': {'clouds': 2.5}}, 'sky.clouds'),
    ({'sky': {'haze': 1}}, 'sky: unknown key'),
    ({'vegetation': {'sides': ['left']}}, 'vegetation.sides'),
    ({'vegetation': {'sway_px': -1.0}}, 'vegetation.sway_px'),
    ({'vegetation': {'trees': 3}}, 'vegetation: unknown key'),
    ({'cloud_shadow': {'strength': 2.0}}, 'cloud_shadow.strength'),
    ({'cloud_shadow': {'velocity': [1.0]}}, 'cloud_shadow.velocity'),
    ({'vehicles': [{'id': 1, 'speed_kmh': 20.0, 'x0': 0.0, 'kind': 'bicycle'}]},
     r'vehicles\[id=1\]\.kind'),
    # A tree line between the camera and the road is refused.
    ({'camera': {'position': [0.0, -40.0, 5.0]}, 'vegetation': {'sides': ['forward']}},
     'vegetation.sides'),
])
def test_bad_disturbance_fields_are_refused_with_the_key_named(change: dict,
                                                               message: str) -> None:
    with pytest.raises(ValueError, match=message):
        scene_from_dict(_scene(**change))


def test_robust_presets_render_with_their_disturbances() -> None:
    for name in ROBUST_PRESETS:
        scene = load_preset(name)
        assert scene.effects.noise_std >= 2.0 and scene.effects.jpeg_quality is not None
        assert scene.effects.shake_px > 0.0 and scene.effects.shake_corr_s > 0.0
    highway = load_preset('robust_highway')
    assert highway.vegetation.swaying and highway.sky.clouds and highway.cloud_shadow.strength
    kinds = {v.kind for v in highway.vehicles}
    assert {'truck', 'motorbike'} <= kinds
    assert min(v.speed_mps for v in highway.vehicles) * 3.6 == pytest.approx(20.0)
    assert max(v.size[0] for v in highway.vehicles) >= 12.0
    frame, truth = SceneRenderer(highway.with_overrides(frames=1)).render_frame(0)
    assert frame.image.shape == (480, 640, 3) and truth.vehicles
