"""
Ready-made scenes, including replicas of the dissertation's experiments.

Presets are plain dicts in the scene-file schema (what a YAML scene file
holds), so ``simulate --dump-scene`` shows a user a starting point:

* ``replica_single`` (160x120, 15 fps): a toy car on a small track seen from
  above at an angle, one run per speed of the dissertation's Table 1 (18.90,
  18.71, 25.82, 26.69, 24.62 cm/s), the runs one after another;
  ``replica_single_1`` .. ``_5`` hold one run each.
* ``replica_pair``: two toy cars at once, one per half of the frame, in
  opposite directions, at the pairs of Table 2; ``replica_pair_1`` .. ``_5``.
* ``highway`` (640x480, 30 fps): 2 + 2 lanes, 60-130 km/h, both directions,
  a truck, one overtaking with partial occlusion.
* ``urban`` (640x360, 25 fps): a two-lane street, lens distortion, sensor
  noise and brightness drift, 30-60 km/h.
* ``hd`` (1280x720, 30 fps): 3 + 3 lanes seen from a gantry.
* ``demo`` (640x480, 30 fps, 10 s): a few vehicles in both directions.

Robustness set, scenes with the disturbances of a real camera (a sky
gradient with drifting clouds, swaying vegetation, sensor noise, JPEG,
correlated camera shake, a cloud shadow, dense traffic):

* ``robust_highway`` (640x480, 30 fps): 3 + 3 lanes, a textureless sky with
  clouds in the far field, trees and bushes swaying beside the road, noise
  sigma 3, JPEG 50, correlated shake 0.3 px, a cloud shadow sweeping the
  road; side-by-side pairs, 14 and 16 m trucks hiding the next lane, a
  motorbike, a car at 20 km/h.
* ``robust_urban`` (640x360, 25 fps): a two-lane one-way street between
  swaying trees, lens distortion, noise sigma 4, JPEG 45, a side-by-side
  pair, a motorbike, a car at 20 km/h.
* ``robust_shake`` (640x480, 30 fps): a still, strongly textured scene
  (bushes, trees) with strong correlated shake (0.5 px) and few vehicles.
* ``replica_single_real``, ``replica_pair_real``: the replicas filmed the
  way a real camera films them: noise sigma 2 (flat regions included), JPEG
  50, correlated shake 0.15 px.

A vehicle's ``x0`` is its centre's road x at time ``t0``: ``_enter`` places
it at the entry point of its direction at its entry time.
"""

import copy

from vspeed_ros.core.render.scene import Scene, scene_from_dict

#: Table 1 of the dissertation: one toy car, measured speeds in cm/s.
TABLE1_CMPS = (18.90, 18.71, 25.82, 26.69, 24.62)
#: Table 2 of the dissertation: two toy cars at once, measured speeds in cm/s.
TABLE2_CMPS = ((5.625, 38.50), (9.4158, 41.81), (11.705, 28.70), (10.896, 33.94),
               (9.7839, 44.424))

# The toy track: the car's centre enters at -x_in, leaves at +x_in (metres).
_TRACK_ENTRY_X = 0.75
_TRACK_GAP_S = 1.0
#: km/h to m/s.
_KMH = 1.0 / 3.6


def _enter(vid: int, speed_mps: float, direction: str, t_enter: float, x_entry: float,
           **extra: object) -> dict:
    """
    Make a vehicle dict whose centre is at ``x_entry`` at time ``t_enter``.

    Parameters
    ----------
    vid : int
        Vehicle id.
    speed_mps : float
        Speed in m/s.
    direction : str
        ``'forward'`` or ``'backward'``.
    t_enter : float
        Time at which the centre is at ``x_entry``.
    x_entry : float
        Road x of the centre then.
    **extra
        Other vehicle keys (``lane``, ``kind``, ``color``, ...).

    Returns
    -------
    dict
        Vehicle block of a scene.

    """
    return dict(id=vid, speed_mps=float(speed_mps), direction=direction, x0=float(x_entry),
                t0=float(t_enter), **extra)


def _replica_base(name: str, lanes_backward: int, frames: int) -> dict:
    """
    Build the replica set-up: 160x120, 15 fps, a toy track seen from above at an angle.

    Parameters
    ----------
    name : str
        Scene name.
    lanes_backward : int
        0 for the single-car track, 1 for the two-car track.
    frames : int
        Number of frames.

    Returns
    -------
    dict
        Scene dict without vehicles.

    """
    return {
        'name': name, 'width': 160, 'height': 120, 'fps': 15.0, 'frames': frames, 'seed': 1,
        'supersample': 4,
        'camera': {'position': [0.0, -0.85, 1.05], 'target': [0.0, 0.0, 0.0],
                   'focal_px': 150.0},
        'road': {'lanes_forward': 1, 'lanes_backward': lanes_backward, 'lane_width': 0.22,
                 'median': 0.0, 'shoulder': 0.04, 'roadside': 1.6, 'x_range': [-2.5, 2.5],
                 'texel': 0.002, 'marking_width': 0.01, 'dash_length': 0.05,
                 'dash_gap': 0.05, 'asphalt': [70, 72, 76], 'verge': [150, 160, 170],
                 'marking': [240, 240, 240]},
        'sun': {'azimuth_deg': 100.0, 'elevation_deg': 70.0, 'ambient': 0.5, 'shadow': 0.35},
    }


def _selected_runs(table: tuple, run: int | None) -> list[tuple[int, object]]:
    """
    Pick the runs of a dissertation table a replica plays.

    Parameters
    ----------
    table : tuple
        :data:`TABLE1_CMPS` or :data:`TABLE2_CMPS`.
    run : int, optional
        1..5 for that run alone; None for all five.

    Returns
    -------
    list of (int, object)
        ``(index, row)`` pairs, the index counting from 0 in the table.

    """
    if run is None:
        return list(enumerate(table))
    return [(run - 1, table[run - 1])]


def _replica_scene(kind: str, run: int | None, lanes_backward: int, vehicles: list,
                   t_end: float) -> dict:
    """
    Wrap the vehicles of a replica's runs in the replica set-up.

    Parameters
    ----------
    kind : str
        ``'single'`` or ``'pair'``.
    run : int, optional
        The run played alone, or None for all five.
    lanes_backward : int
        0 for the single-car track, 1 for the two-car track.
    vehicles : list
        Vehicle blocks.
    t_end : float
        Time after the last run's gap, seconds.

    Returns
    -------
    dict
        Scene dict.

    """
    name = f'replica_{kind}' if run is None else f'replica_{kind}_{run}'
    scene = _replica_base(name, lanes_backward, int(round((t_end - _TRACK_GAP_S + 0.5) * 15.0)))
    scene['vehicles'] = vehicles
    return scene


def replica_single(run: int | None = None) -> dict:
    """
    Table 1 replica: one toy car per run, runs in sequence (or one run).

    Parameters
    ----------
    run : int, optional
        1..5 for that run alone; None for all five in sequence.

    Returns
    -------
    dict
        Scene dict.

    """
    vehicles, t = [], 0.0
    for index, cmps in _selected_runs(TABLE1_CMPS, run):
        v = cmps / 100.0
        vehicles.append(_enter(index + 1, v, 'forward', t, -_TRACK_ENTRY_X, kind='toy',
                               color=[40, 40, 210]))
        t += 2.0 * _TRACK_ENTRY_X / v + _TRACK_GAP_S
    return _replica_scene('single', run, 0, vehicles, t)


def replica_pair(run: int | None = None) -> dict:
    """
    Table 2 replica: two toy cars at once, opposite directions, pairs in sequence.

    Parameters
    ----------
    run : int, optional
        1..5 for that pair alone; None for all five in sequence.

    Returns
    -------
    dict
        Scene dict.

    """
    vehicles, t = [], 0.0
    for index, (slow, fast) in _selected_runs(TABLE2_CMPS, run):
        vehicles.append(_enter(2 * index + 1, slow / 100.0, 'forward', t, -_TRACK_ENTRY_X,
                               kind='toy', color=[40, 40, 210]))
        vehicles.append(_enter(2 * index + 2, fast / 100.0, 'backward', t, _TRACK_ENTRY_X,
                               kind='toy', color=[200, 120, 30]))
        t += 2.0 * _TRACK_ENTRY_X / (min(slow, fast) / 100.0) + _TRACK_GAP_S
    scene = _replica_scene('pair', run, 1, vehicles, t)
    # A strip between the two lanes keeps each car in its half of the frame.
    scene['road']['median'] = 0.16
    return scene


def _road_scene(name: str, size: tuple[int, int], fps: float, frames: int, seed: int,
                supersample: int, camera: dict, road: dict, vehicles: list,
                **blocks: object) -> dict:
    """
    Assemble a road scene dict in the scene-file schema, keys in file order.

    Parameters
    ----------
    name : str
        Scene name.
    size : tuple of int
        Image width and height, pixels.
    fps : float
        Frame rate.
    frames : int
        Number of frames.
    seed : int
        Random seed.
    supersample : int
        Supersampling factor.
    camera : dict
        ``camera`` block.
    road : dict
        ``road`` block.
    vehicles : list
        Vehicle blocks.
    **blocks
        Further blocks (``sun``, ``effects``, ``sky``, ...), in file order.

    Returns
    -------
    dict
        Scene dict.

    """
    return {'name': name, 'width': size[0], 'height': size[1], 'fps': fps, 'frames': frames,
            'seed': seed, 'supersample': supersample, 'camera': camera, 'road': road,
            **blocks, 'vehicles': vehicles}


def highway() -> dict:
    """
    Multi-lane highway, 640x480 at 30 fps, 60-130 km/h both ways, one overtaking.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -30.0, 150.0
    vehicles = [
        # Car 2 overtakes car 1 at t = 2 s, x = 20 m, in mid view, hiding part of it.
        _enter(1, 90 * _KMH, 'forward', 0.0, f_in, lane=0),
        _enter(2, 120 * _KMH, 'forward', 0.5, f_in, lane=1),
        _enter(3, 80 * _KMH, 'forward', 3.2, f_in, lane=0, kind='truck'),
        # Car 4 passes the truck near the camera: the truck hides part of it.
        _enter(4, 130 * _KMH, 'forward', 3.5, f_in, lane=1),
        _enter(5, 60 * _KMH, 'forward', 7.0, f_in, lane=0, kind='van'),
        _enter(6, 100 * _KMH, 'backward', 0.0, b_in - 40.0, lane=0),
        _enter(7, 110 * _KMH, 'backward', 2.5, b_in, lane=1),
        _enter(8, 70 * _KMH, 'backward', 4.0, b_in, lane=0, kind='van'),
        _enter(9, 125 * _KMH, 'backward', 6.5, b_in, lane=1),
    ]
    return _road_scene(
        'highway', (640, 480), 30.0, 300, seed=2, supersample=3,
        camera={'position': [-8.0, -14.0, 11.0], 'target': [28.0, 0.0, 0.0],
                'focal_px': 560.0},
        road={'lanes_forward': 2, 'lanes_backward': 2, 'lane_width': 3.5, 'median': 2.0,
              'shoulder': 2.0, 'roadside': 25.0, 'x_range': [-60.0, 240.0], 'texel': 0.04},
        sun={'azimuth_deg': 120.0, 'elevation_deg': 60.0},
        vehicles=vehicles)


def urban() -> dict:
    """
    Urban street, 640x360 at 25 fps, lens distortion, noise and brightness drift.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -25.0, 90.0
    vehicles = [
        _enter(1, 40 * _KMH, 'forward', 0.0, f_in + 10.0),
        _enter(2, 55 * _KMH, 'forward', 3.5, f_in, kind='van'),
        _enter(3, 30 * _KMH, 'forward', 6.0, f_in),
        _enter(4, 50 * _KMH, 'backward', 1.0, b_in),
        _enter(5, 60 * _KMH, 'backward', 5.0, b_in),
        _enter(6, 35 * _KMH, 'backward', 8.0, b_in - 20.0),
    ]
    return _road_scene(
        'urban', (640, 360), 25.0, 300, seed=3, supersample=3,
        camera={'position': [-4.0, -10.0, 6.5], 'target': [16.0, 0.0, 0.0],
                'focal_px': 380.0, 'dist_coeffs': [-0.28, 0.08, 0.0, 0.0, 0.0]},
        road={'lanes_forward': 1, 'lanes_backward': 1, 'lane_width': 3.3, 'median': 0.0,
              'shoulder': 2.5, 'roadside': 15.0, 'x_range': [-50.0, 150.0], 'texel': 0.03,
              'verge': [150, 150, 155]},
        sun={'azimuth_deg': 60.0, 'elevation_deg': 45.0},
        effects={'noise_std': 3.0, 'brightness_drift': 0.08, 'drift_period_s': 7.0},
        vehicles=vehicles)


def hd() -> dict:
    """
    HD motorway, 1280x720 at 30 fps, 3 + 3 lanes seen from a gantry.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -5.0, 170.0
    vehicles = [
        _enter(1, 100 * _KMH, 'forward', 0.0, f_in + 30.0, lane=0),
        _enter(2, 120 * _KMH, 'forward', 1.5, f_in, lane=1),
        _enter(3, 85 * _KMH, 'forward', 3.0, f_in, lane=0, kind='truck'),
        _enter(4, 130 * _KMH, 'forward', 4.5, f_in, lane=2),
        _enter(5, 95 * _KMH, 'backward', 0.0, b_in - 60.0, lane=1),
        _enter(6, 110 * _KMH, 'backward', 2.0, b_in, lane=2),
        _enter(7, 80 * _KMH, 'backward', 3.5, b_in, lane=0, kind='van'),
        _enter(8, 125 * _KMH, 'backward', 5.0, b_in, lane=1),
    ]
    return _road_scene(
        'hd', (1280, 720), 30.0, 240, seed=4, supersample=2,
        camera={'position': [-12.0, -6.0, 12.0], 'target': [35.0, 0.0, 0.0],
                'focal_px': 1100.0},
        road={'lanes_forward': 3, 'lanes_backward': 3, 'lane_width': 3.6, 'median': 3.0,
              'shoulder': 2.5, 'roadside': 25.0, 'x_range': [-40.0, 260.0], 'texel': 0.04},
        sun={'azimuth_deg': 200.0, 'elevation_deg': 50.0},
        vehicles=vehicles)


def _demo_view() -> dict:
    """
    Return the camera and road of the demo scene, shared by ``robust_shake``.

    Returns
    -------
    dict
        Fresh ``camera`` and ``road`` blocks, as keyword arguments of
        :func:`_road_scene`.

    """
    return {'camera': {'position': [-6.0, -12.0, 9.0], 'target': [22.0, 0.0, 0.0],
                       'focal_px': 520.0},
            'road': {'lanes_forward': 1, 'lanes_backward': 1, 'lane_width': 3.5,
                     'median': 0.0, 'shoulder': 1.5, 'roadside': 20.0,
                     'x_range': [-50.0, 200.0], 'texel': 0.04}}


def demo() -> dict:
    """
    Build the demo scene: 640x480 at 30 fps, 10 s, vehicles in both directions.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -25.0, 110.0
    vehicles = [
        _enter(1, 72 * _KMH, 'forward', 0.0, f_in + 15.0),
        _enter(2, 54 * _KMH, 'backward', 0.5, b_in - 30.0, kind='van'),
        _enter(3, 90 * _KMH, 'forward', 4.0, f_in),
        _enter(4, 80 * _KMH, 'backward', 5.5, b_in),
    ]
    return _road_scene(
        'demo', (640, 480), 30.0, 300, seed=5, supersample=3,
        **_demo_view(),
        vehicles=vehicles)


def _real_camera(noise: float, jpeg: int, shake_px: float, corr_s: float) -> dict:
    """
    Effects block of a real camera: noise, JPEG, correlated shake.

    Parameters
    ----------
    noise : float
        Sensor noise sigma, grey levels.
    jpeg : int
        JPEG quality.
    shake_px : float
        Shake sigma, pixels.
    corr_s : float
        Shake correlation time, seconds.

    Returns
    -------
    dict
        ``effects`` block.

    """
    return {'noise_std': noise, 'jpeg_quality': jpeg, 'shake_px': shake_px,
            'shake_corr_s': corr_s}


#: A blue sky: horizon and zenith colours (BGR).
_SKY = {'horizon': [215, 200, 185], 'zenith': [225, 165, 115], 'gradient_deg': 25.0}


def robust_highway() -> dict:
    """
    Highway with the disturbances of a real camera and dense traffic.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -30.0, 150.0
    vehicles = [
        # A pair side by side at the same speed, forward lanes 0 and 1.
        _enter(1, 100 * _KMH, 'forward', 0.0, f_in, lane=0),
        _enter(2, 100 * _KMH, 'forward', 0.0, f_in, lane=1),
        _enter(3, 110 * _KMH, 'forward', 1.0, f_in, lane=2, kind='motorbike'),
        # A 14 m truck in lane 0 hides the car passing it in lane 1.
        _enter(4, 80 * _KMH, 'forward', 2.0, f_in, lane=0, kind='truck', size=[14.0, 2.5, 4.0]),
        _enter(5, 95 * _KMH, 'forward', 2.6, f_in, lane=1),
        _enter(6, 120 * _KMH, 'forward', 5.0, f_in, lane=2),
        _enter(7, 70 * _KMH, 'forward', 6.0, f_in, lane=1, kind='van'),
        # A car at 20 km/h in the outer backward lane, in view from the start.
        _enter(8, 20 * _KMH, 'backward', 0.0, 60.0, lane=0),
        # A pair side by side at the same speed, backward lanes 1 and 2.
        _enter(9, 90 * _KMH, 'backward', 1.0, b_in, lane=1),
        _enter(10, 90 * _KMH, 'backward', 1.0, b_in, lane=2),
        # A 16 m truck in the lane nearest the camera hides the car in lane 1.
        _enter(11, 80 * _KMH, 'backward', 3.0, b_in, lane=2, kind='truck',
               size=[16.0, 2.55, 4.0]),
        _enter(12, 110 * _KMH, 'backward', 4.0, b_in, lane=1),
    ]
    return _road_scene(
        'robust_highway', (640, 480), 30.0, 300, seed=11, supersample=2,
        camera={'position': [-8.0, -16.0, 12.0], 'target': [45.0, 0.0, 0.0],
                'focal_px': 560.0},
        road={'lanes_forward': 3, 'lanes_backward': 3, 'lane_width': 3.6, 'median': 3.0,
              'shoulder': 2.5, 'roadside': 25.0, 'x_range': [-60.0, 300.0], 'texel': 0.05},
        sun={'azimuth_deg': 150.0, 'elevation_deg': 55.0},
        effects=_real_camera(3.0, 50, 0.3, 0.5),
        sky=dict(_SKY, clouds=5, cloud_size_px=28.0, cloud_speed_px_s=5.0),
        vegetation={'sides': ['forward', 'backward'], 'offset_m': 1.0, 'depth_m': 6.0,
                    'height_m': 9.0, 'cover': 0.6, 'sway_px': 1.5, 'sway_hz': 0.7},
        cloud_shadow={'strength': 0.35, 'radius_m': 30.0, 'softness': 0.6,
                      'start': [25.0, -45.0], 'velocity': [1.0, 7.0]},
        vehicles=vehicles)


def robust_urban() -> dict:
    """
    Two-lane one-way street between swaying trees, noisy and compressed.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in = -25.0
    vehicles = [
        # A pair side by side at the same speed.
        _enter(1, 40 * _KMH, 'forward', 0.5, f_in, lane=0),
        _enter(2, 40 * _KMH, 'forward', 0.5, f_in, lane=1),
        _enter(3, 20 * _KMH, 'forward', 2.5, f_in, lane=1),
        _enter(4, 45 * _KMH, 'forward', 3.0, f_in, lane=0, kind='motorbike'),
        _enter(5, 35 * _KMH, 'forward', 6.5, f_in, lane=0, kind='van'),
        _enter(6, 50 * _KMH, 'forward', 8.5, f_in, lane=0),
    ]
    return _road_scene(
        'robust_urban', (640, 360), 25.0, 300, seed=12, supersample=2,
        camera={'position': [-4.0, -9.0, 6.5], 'target': [18.0, 0.0, 0.0],
                'focal_px': 380.0, 'dist_coeffs': [-0.2, 0.05, 0.0, 0.0, 0.0]},
        road={'lanes_forward': 2, 'lanes_backward': 0, 'lane_width': 3.3, 'median': 0.0,
              'shoulder': 2.5, 'roadside': 15.0, 'x_range': [-50.0, 150.0], 'texel': 0.03,
              'verge': [150, 150, 155]},
        sun={'azimuth_deg': 60.0, 'elevation_deg': 45.0},
        effects=_real_camera(4.0, 45, 0.15, 0.3),
        sky=dict(_SKY, clouds=3),
        vegetation={'sides': ['forward', 'backward'], 'offset_m': 1.0, 'depth_m': 4.0,
                    'height_m': 8.0, 'cover': 0.7, 'sway_px': 1.5, 'sway_hz': 0.8,
                    'sway_scale_px': 40.0},
        vehicles=vehicles)


def robust_shake() -> dict:
    """
    Still, strongly textured scene under strong correlated shake, few vehicles.

    Returns
    -------
    dict
        Scene dict.

    """
    f_in, b_in = -25.0, 110.0
    vehicles = [
        _enter(1, 70 * _KMH, 'forward', 0.5, f_in),
        _enter(2, 60 * _KMH, 'backward', 2.0, b_in - 30.0),
        _enter(3, 50 * _KMH, 'forward', 5.0, f_in, kind='van'),
    ]
    return _road_scene(
        'robust_shake', (640, 480), 30.0, 300, seed=13, supersample=2,
        **_demo_view(),
        effects=_real_camera(2.0, 55, 0.5, 0.3),
        sky=dict(_SKY),
        vegetation={'sides': ['forward', 'backward'], 'offset_m': 0.5, 'depth_m': 8.0,
                    'height_m': 7.0, 'cover': 0.8, 'sway_px': 0.0},
        vehicles=vehicles)


def replica_real(kind: str) -> dict:
    """
    Build a replica filmed like a real camera: noise sigma 2, JPEG 50, shake.

    Parameters
    ----------
    kind : str
        ``'single'`` or ``'pair'``.

    Returns
    -------
    dict
        Scene dict.

    """
    scene = replica_single() if kind == 'single' else replica_pair()
    scene['name'] = f'replica_{kind}_real'
    scene['effects'] = _real_camera(2.0, 50, 0.15, 0.3)
    return scene


def _builders() -> dict:
    """
    Preset name -> function returning its scene dict.

    Returns
    -------
    dict
        Name to zero-argument builder.

    """
    names = {'replica_single': replica_single, 'replica_pair': replica_pair,
             'highway': highway, 'urban': urban, 'hd': hd, 'demo': demo}
    for run in range(1, 6):
        names[f'replica_single_{run}'] = (lambda r=run: replica_single(r))
    for run in range(1, 6):
        names[f'replica_pair_{run}'] = (lambda r=run: replica_pair(r))
    names.update({'robust_highway': robust_highway, 'robust_urban': robust_urban,
                  'robust_shake': robust_shake,
                  'replica_single_real': lambda: replica_real('single'),
                  'replica_pair_real': lambda: replica_real('pair')})
    return names


#: The robustness set: scenes with the disturbances of a real camera.
ROBUST_PRESETS = ('robust_highway', 'robust_urban', 'robust_shake', 'replica_single_real',
                  'replica_pair_real')


#: Names accepted by :func:`load_preset`.
PRESETS = tuple(_builders())


def preset_dict(name: str) -> dict:
    """
    Return the scene dict (YAML schema) of a preset.

    Parameters
    ----------
    name : str
        A name in :data:`PRESETS`.

    Returns
    -------
    dict
        A fresh copy, safe to modify.

    Raises
    ------
    ValueError
        If there is no such preset.

    """
    builders = _builders()
    if name not in builders:
        raise ValueError(f'unknown preset {name!r}; presets: {", ".join(PRESETS)}')
    return copy.deepcopy(builders[name]())


def load_preset(name: str) -> Scene:
    """
    Load a preset scene, validated.

    Parameters
    ----------
    name : str
        A name in :data:`PRESETS`.

    Returns
    -------
    Scene
        The scene.

    Raises
    ------
    ValueError
        If there is no such preset.

    """
    return scene_from_dict(preset_dict(name))
