"""Road-unit motion threshold: the image-to-road scale map and its masks, with exact answers."""

import numpy as np
import pytest

from vspeed_ros.core.camera.camera import CameraModel
from vspeed_ros.core.camera.road_scale import RoadScale
from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.segmentation import MotionSegmenter
from vspeed_ros.core.pipeline.frame_pipeline import BlobStep

WIDTH, HEIGHT, FOCAL = 160, 120, 200.0
K = [[FOCAL, 0.0, WIDTH / 2], [0.0, FOCAL, HEIGHT / 2], [0.0, 0.0, 1.0]]


def nadir_camera(height_m: float) -> CameraModel:
    """Return a camera looking straight down from height_m (image x = road x, y = -road y)."""
    return CameraModel.looking_at([0.0, 0.0, height_m], [0.0, 0.0, 0.0], K, WIDTH, HEIGHT)


def test_nadir_scale_is_the_ground_sample_distance():
    # Straight down from H, the plane z = h is (H - h) / f metres per pixel everywhere.
    scale = RoadScale.from_mapping(nadir_camera(10.0), WIDTH, HEIGHT, plane_height=2.0)
    gsd = (10.0 - 2.0) / FOCAL
    j = scale.jacobian
    assert scale.shape == (HEIGHT, WIDTH)
    np.testing.assert_allclose(j[0], gsd, rtol=1e-5)       # dx/du
    np.testing.assert_allclose(j[3], -gsd, rtol=1e-5)      # dy/dv: image down is road -y
    np.testing.assert_allclose(j[1], 0.0, atol=1e-7)
    np.testing.assert_allclose(j[2], 0.0, atol=1e-7)
    np.testing.assert_allclose(scale.ground_sample_distance(), gsd, rtol=1e-5)


def test_tilted_scale_at_the_principal_point_is_the_analytic_one():
    # Pitch t below the horizon from height H: the optical axis meets the road at range
    # D = H / sin t; one pixel there covers D / f across the view and D / (f sin t) along it.
    height, pitch = 8.0, np.radians(30.0)
    camera = CameraModel.looking_at([0.0, 0.0, height], [height / np.tan(pitch), 0.0, 0.0],
                                    K, WIDTH, HEIGHT)
    scale = RoadScale.from_mapping(camera, WIDTH, HEIGHT)
    distance = height / np.sin(pitch)
    j = scale.jacobian[:, HEIGHT // 2, WIDTH // 2]
    assert abs(j[2]) == pytest.approx(distance / FOCAL, rel=1e-4)                # dy/du
    assert abs(j[1]) == pytest.approx(distance / (FOCAL * np.sin(pitch)), rel=1e-4)  # dx/dv
    assert abs(j[0]) < 1e-6 and abs(j[3]) < 1e-6


def test_pixels_above_the_horizon_never_move():
    # Pitch 10 degrees, vertical half field of view 16.7 degrees: the top rows see the sky.
    pitch = np.radians(10.0)
    camera = CameraModel.looking_at([0.0, 0.0, 6.0], [6.0 / np.tan(pitch), 0.0, 0.0],
                                    K, WIDTH, HEIGHT)
    scale = RoadScale.from_mapping(camera, WIDTH, HEIGHT)
    horizon = HEIGHT / 2 - FOCAL * np.tan(pitch)          # image row of the horizon
    assert not scale.jacobian[:, :int(horizon) - 1].any()
    assert scale.jacobian[:, int(horizon) + 2:].any(axis=0).all()
    flow = np.full((HEIGHT, WIDTH, 2), 3.0, np.float32)
    speed2 = scale.speed_squared(flow, 1 / 30)
    assert not speed2[:int(horizon) - 1].any() and np.isfinite(speed2).all()


def test_road_speed_of_a_uniform_flow():
    scale = RoadScale.from_mapping(nadir_camera(10.0), WIDTH, HEIGHT)
    flow = np.zeros((HEIGHT, WIDTH, 2), np.float32)
    flow[..., 0], flow[..., 1] = 3.0, 4.0                   # 5 px per frame
    speed2 = scale.speed_squared(flow, 0.1)
    # |J V| / dt = 5 px * (10 / 200) m/px / 0.1 s = 2.5 m/s.
    np.testing.assert_allclose(speed2, 2.5 ** 2, rtol=1e-4)
    flow[0, 0] = np.nan
    assert scale.speed_squared(flow, 0.1)[0, 0] == 0.0


class RoadOnlyMapping:
    """A plane homography stand-in: maps the road plane only, refuses other heights."""

    def image_to_road(self, u, v, height=0.0):
        if np.any(np.asarray(height) != 0.0):
            raise ValueError('height must be 0')
        return 0.1 * np.asarray(u, float), 0.3 * np.asarray(v, float)


def test_a_road_only_mapping_is_used_on_the_road_plane():
    scale = RoadScale.from_mapping(RoadOnlyMapping(), 8, 6, plane_height=0.7)
    np.testing.assert_allclose(scale.jacobian[0], 0.1, rtol=1e-6)
    np.testing.assert_allclose(scale.jacobian[3], 0.3, rtol=1e-6)


@pytest.mark.parametrize('call, message', [
    (lambda s: s.speed_squared(np.zeros((6, 8, 2), np.float32), 0.0), 'dt'),
    (lambda s: s.speed_squared(np.zeros((6, 9, 2), np.float32), 0.1), 'flow'),
])
def test_bad_speed_inputs_are_refused(call, message):
    scale = RoadScale.from_mapping(RoadOnlyMapping(), 8, 6)
    with pytest.raises(ValueError, match=message):
        call(scale)


def test_bad_jacobian_is_refused():
    with pytest.raises(ValueError, match='shape'):
        RoadScale(np.zeros((3, 4, 4)))
    with pytest.raises(ValueError, match='NaN'):
        RoadScale(np.full((4, 2, 2), np.nan))


def near_and_far_scene():
    """
    Return a flow with a near fast-in-pixels and a far slow-in-pixels vehicle, and its scale.

    Both move at 15 m/s (dt = 1/30 s): the near one 10 px/frame at 0.05 m/px
    (60 x 60 px, rows 120-179), the far one 1 px/frame at 0.5 m/px (10 x 20 px,
    rows 20-29). The frame mean of |V|^2 is 100 * 3600 / 40000 = 9, so the
    seed's threshold 0.5 * 9 = 4.5 (px/frame)^2 is above the far one's 1.
    """
    flow = np.zeros((200, 200, 2), np.float32)
    flow[120:180, 70:130, 0] = 10.0
    flow[20:30, 40:60, 0] = 1.0
    jacobian = np.zeros((4, 200, 200), np.float32)
    jacobian[0, :100], jacobian[3, :100] = 0.5, 0.5
    jacobian[0, 100:], jacobian[3, 100:] = 0.05, 0.05
    return flow, RoadScale(jacobian)


def boxes_of(mask):
    """Return the sorted (x0, y0, w, h) boxes of a mask's blobs."""
    return sorted(tuple(int(b[n]) for n in ('x0', 'y0', 'w', 'h')) for b in find_blobs(mask, None))


def test_far_slow_blob_is_kept_whole_in_road_units_only():
    flow, scale = near_and_far_scene()
    filters = {'median_size': 1, 'close_size': 0, 'open_size': 0}
    image = MotionSegmenter(**filters).segment(flow)
    assert boxes_of(image) == [(70, 120, 60, 60)]           # the far vehicle is lost
    road = MotionSegmenter(road_floor=5.0, **filters)
    mask = road.segment(flow, scale.speed_squared(flow, 1 / 30))
    assert boxes_of(mask) == [(40, 20, 20, 10), (70, 120, 60, 60)]
    assert road.threshold == pytest.approx(25.0)            # road_floor^2, (m/s)^2
    # Both vehicles are whole: every pixel of each box is set.
    assert int(mask[20:30, 40:60].min()) == 255 and int(mask[120:180, 70:130].min()) == 255


def test_road_units_keep_the_pixel_noise_floor():
    # Far pixels (0.5 m/px) moving 0.6 px/frame are 9 m/s on the road, above a 5 m/s floor,
    # but below a 1 (px/frame)^2 pixel floor they are the flow's noise.
    flow, scale = near_and_far_scene()
    flow[20:30, 40:60, 0] = 0.6
    segmenter = MotionSegmenter(road_floor=5.0, road_pixel_floor=1.0, median_size=1,
                                close_size=0, open_size=0)
    mask = segmenter.segment(flow, scale.speed_squared(flow, 1 / 30))
    assert boxes_of(mask) == [(70, 120, 60, 60)]


def test_road_factor_uses_the_mean_over_moving_pixels():
    # Moving pixels (|V|^2 >= 0.5): 3600 near at 15 m/s and 200 far at 15 m/s, mean 225.
    flow, scale = near_and_far_scene()
    segmenter = MotionSegmenter(road_floor=1.0, road_factor=0.5, median_size=1,
                                close_size=0, open_size=0)
    segmenter.segment(flow, scale.speed_squared(flow, 1 / 30))
    assert segmenter.threshold == pytest.approx(0.5 * 225.0, rel=1e-4)


def test_noise_level_is_a_running_median():
    # A pixel block of steady noise 1.0 (px/frame)^2: B rises by `step` a frame up to 1.0
    # (then stays within a step of it), the block needs |V|^2 >= 3 B and is masked out; a
    # new block of 4 still moves.
    flow = np.zeros((40, 40, 2), np.float32)
    flow[5:15, 5:15, 0] = 1.0
    segmenter = MotionSegmenter(noise_factor=3.0, noise_step=0.05, median_size=1,
                                close_size=0, open_size=0)
    for frame in range(1, 31):
        mask = segmenter.segment(flow)
        level = segmenter.noise_level[10, 10]
        if frame < 20:
            assert level == pytest.approx(0.05 * frame, abs=1e-5)
        else:
            assert abs(level - 1.0) <= 0.05 + 1e-5
    assert boxes_of(mask) == []
    flow[25:35, 25:35, 0] = 2.0
    assert boxes_of(segmenter.segment(flow)) == [(25, 25, 10, 10)]


def test_blob_step_thresholds_in_road_units_with_a_calibration():
    camera = nadir_camera(10.0)                 # 0.05 m/px on the road
    flow = np.zeros((HEIGHT, WIDTH, 2), np.float32)
    flow[40:60, 30:70, 0] = 2.0                 # 2 px/frame * 0.05 m/px * 30 /s = 3 m/s
    # Road units are a seed-mode threshold (the motion evidence has its own noise model).
    params = {'segmentation.mode': 'seed', 'segmentation.space': 'road',
              'segmentation.road_floor': 2.5, 'tracking.measure_point': 'centroid'}
    step = BlobStep(params, camera)
    mask, blobs = step.process(flow, 1 / 30)
    assert len(blobs) == 1 and step.road_scale(WIDTH, HEIGHT).shape == (HEIGHT, WIDTH)
    # At 15 frames/s the same flow is 1.5 m/s: below the road floor.
    assert len(step.process(flow, 1 / 15)[1]) == 0
    with pytest.raises(ValueError, match='dt'):
        step.process(flow)
    # Image units (the default) and no calibration give the same mask.
    image_mask, _ = BlobStep({'segmentation.mode': 'seed'}, camera).process(flow, 1 / 30)
    np.testing.assert_array_equal(image_mask,
                                  BlobStep({'segmentation.mode': 'seed'}).process(flow)[0])
