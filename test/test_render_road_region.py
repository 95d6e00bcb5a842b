"""The road region polygon of a rendered scene: exact road edges, a ROS parameter file."""

import cv2
import numpy as np

from vspeed_ros.core.pipeline.params import load_params_yaml
from vspeed_ros.core.render import load_preset
from vspeed_ros.core.render.render import scene_camera
from vspeed_ros.core.render.road_region import road_polygon, road_region_mask, roi_params_text


def _inside(polygon, u, v):
    """Return the signed distances of pixels to a polygon (> 0 inside)."""
    contour = np.asarray(polygon, np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(contour, (float(a), float(b)), True)
                     for a, b in zip(u, v)])


def _edge_pixels(scene, camera, y, height=0.0):
    """Project road points at lateral offset y, over x in view, well inside the image."""
    xs = np.linspace(-20.0, 120.0, 200)
    u, v = camera.road_to_image(xs, np.full_like(xs, y), np.full_like(xs, height))
    keep = (np.isfinite(u) & (u > 5) & (u < scene.width - 6) & (v > 5)
            & (v < scene.height - 6))
    return u[keep], v[keep]


def test_flat_region_is_bounded_by_the_projected_road_edges():
    # height 0, margin 0: the region is the carriageway on z = 0 exactly.
    scene = load_preset('demo')
    camera = scene_camera(scene)
    polygon = road_polygon(scene, camera, height_m=0.0, margin_m=0.0)
    road = scene.road
    left = road.half_width_backward + road.shoulder
    right = -(road.half_width_forward + road.shoulder)
    for y_in, y_out in ((left - 0.3, left + 0.3), (right + 0.3, right - 0.3)):
        u_in, v_in = _edge_pixels(scene, camera, y_in)
        u_out, v_out = _edge_pixels(scene, camera, y_out)
        assert len(u_in) > 20 and len(u_out) > 20
        assert (_inside(polygon, u_in, v_in) >= 0).all()
        assert (_inside(polygon, u_out, v_out) < 0).all()


def test_region_grows_with_vehicle_height_and_margin():
    scene = load_preset('demo')
    camera = scene_camera(scene)
    flat = road_region_mask(scene, camera, height_m=0.0, margin_m=0.0) > 0
    tall = road_region_mask(scene, camera, height_m=4.0, margin_m=1.0) > 0
    assert (tall | flat).sum() == tall.sum() and tall.sum() > flat.sum()
    # The top of a 4 m truck in the outer lane is inside the tall region only.
    road = scene.road
    y = road.half_width_backward - 0.5 * road.lane_width
    u, v = _edge_pixels(scene, camera, y, height=4.0)
    polygon = road_polygon(scene, camera, height_m=4.0, margin_m=1.0)
    assert (_inside(polygon, u, v) >= -1.0).all()


def test_roi_params_file_round_trips(tmp_path):
    scene = load_preset('demo')
    polygon = road_polygon(scene, scene_camera(scene))
    path = tmp_path / 'roi.yaml'
    path.write_text(roi_params_text(polygon))
    assert list(load_params_yaml(path)['blobs.roi']) == polygon
    assert len(polygon) >= 6 and len(polygon) % 2 == 0
