"""
Scene description of a synthetic traffic video: dataclasses, YAML, validation.

A scene is a fixed camera over a straight road (REP-103 road frame: x along
the road, y across it to the left, z up, the road plane z = 0), vehicles
moving along lanes at known speeds, a sun, and optional image effects and
disturbances of a real camera (a sky with drifting clouds, swaying
vegetation, a cloud shadow, correlated camera shake; all off by default).
Every number in it is exact ground truth. A scene file is YAML with the
keys of :class:`Scene` (nested blocks ``camera``, ``road``, ``sun``,
``effects``, ``sky``, ``vegetation``, ``cloud_shadow`` and a list
``vehicles``); unknown keys and bad values are refused with a message that
names them.
"""

from dataclasses import asdict, dataclass, field, fields, replace
import math
from pathlib import Path
import typing
from typing import Any, Mapping

from vspeed_ros.core.formats.text_files import load_yaml_file
import yaml

#: Default vehicle size (length, width, height) in metres by kind.
VEHICLE_SIZES = {
    'car': (4.4, 1.8, 1.45),
    'van': (5.2, 2.0, 2.2),
    'truck': (11.0, 2.5, 3.5),
    'toy': (0.20, 0.09, 0.065),
    'motorbike': (2.1, 0.8, 1.4),
}

#: Sky colour (BGR) at the horizon by default (the flat sky of scenes without
#: a gradient; distant ground fades into it).
SKY_HORIZON = (215, 200, 185)

#: Sides of the road a vegetation band may line.
SIDES = ('forward', 'backward')

#: Body colours (BGR) given to vehicles that name none, chosen by id.
PALETTE = (
    (40, 40, 200), (200, 90, 30), (235, 235, 235), (30, 30, 30), (40, 170, 230),
    (60, 140, 40), (150, 150, 150), (120, 40, 120), (20, 90, 170), (190, 190, 60),
)

DIRECTIONS = ('forward', 'backward')


@dataclass(frozen=True)
class CameraSpec:
    """
    A pinhole camera placed in the road frame.

    Attributes
    ----------
    position : tuple of float
        Camera centre ``(x, y, z)`` in metres.
    target : tuple of float
        Road point on the optical axis.
    focal_px : float
        Focal length ``fx = fy`` in pixels.
    principal_point : tuple of float or None
        ``(cx, cy)`` in pixels; None: the image centre ``((W - 1) / 2, (H - 1) / 2)``.
    dist_coeffs : tuple of float
        ``plumb_bob`` coefficients ``(k1, k2, p1, p2, k3)``.
    roll_deg : float
        Rotation about the optical axis, degrees (clockwise in the image).

    """

    position: tuple = (0.0, -15.0, 8.0)
    target: tuple = (0.0, 0.0, 0.0)
    focal_px: float = 500.0
    principal_point: tuple | None = None
    dist_coeffs: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    roll_deg: float = 0.0

    def __post_init__(self) -> None:
        """Validate the camera block."""
        _check_vector(self.position, 3, 'camera.position')
        _check_vector(self.target, 3, 'camera.target')
        _check_positive(self.focal_px, 'camera.focal_px')
        if self.principal_point is not None:
            _check_vector(self.principal_point, 2, 'camera.principal_point')
        _check_vector(self.dist_coeffs, 5, 'camera.dist_coeffs')
        _check_finite(self.roll_deg, 'camera.roll_deg')
        if math.dist(self.position, self.target) < 1e-9:
            raise ValueError('camera.target: coincides with camera.position')
        if self.position[2] <= 0.0:
            raise ValueError(f'camera.position: z must be above the road (> 0), '
                             f'got {self.position[2]}')


@dataclass(frozen=True)
class RoadSpec:
    """
    A straight road along x with lanes in both directions and a roadside.

    Lanes of the ``forward`` direction (+x) lie at ``y < 0`` (right-hand
    traffic; y points left), ``backward`` lanes at ``y > 0``. Lane 0 of a
    direction is its outermost (right-hand) lane, numbers grow toward the
    centre line.

    Attributes
    ----------
    lanes_forward, lanes_backward : int
        Number of lanes per direction (one may be 0).
    lane_width : float
        Lane width in metres.
    median : float
        Width of the gap between the two directions, metres (0: a centre line).
    shoulder : float
        Paved width outside the outer edge lines, metres.
    roadside : float
        Width of the textured verge beyond each shoulder, metres.
    x_range : tuple of float
        Extent ``(x_min, x_max)`` of the road texture; the road continues
        (mirrored) beyond it.
    texel : float
        Texture resolution, metres per texel.
    marking_width : float
        Width of the painted lines, metres.
    dash_length, dash_gap : float
        Dashed lane-separator pattern, metres.
    asphalt, verge, marking : tuple of int
        BGR colours of the road surface, verge and paint.

    """

    lanes_forward: int = 1
    lanes_backward: int = 1
    lane_width: float = 3.5
    median: float = 0.0
    shoulder: float = 1.0
    roadside: float = 15.0
    x_range: tuple = (-100.0, 200.0)
    texel: float = 0.05
    marking_width: float = 0.15
    dash_length: float = 3.0
    dash_gap: float = 9.0
    asphalt: tuple = (92, 95, 98)
    verge: tuple = (60, 120, 85)
    marking: tuple = (235, 235, 235)

    def __post_init__(self) -> None:
        """Validate the road block."""
        for name in ('lanes_forward', 'lanes_backward'):
            _check_int(getattr(self, name), 0, 8, f'road.{name}')
        if self.lanes_forward + self.lanes_backward == 0:
            raise ValueError('road: needs at least one lane (lanes_forward + lanes_backward)')
        for name in ('lane_width', 'texel', 'marking_width', 'dash_length'):
            _check_positive(getattr(self, name), f'road.{name}')
        for name in ('median', 'shoulder', 'roadside', 'dash_gap'):
            _check_non_negative(getattr(self, name), f'road.{name}')
        _check_vector(self.x_range, 2, 'road.x_range')
        if self.x_range[1] <= self.x_range[0]:
            raise ValueError(f'road.x_range: needs x_min < x_max, got {list(self.x_range)}')
        for name in ('asphalt', 'verge', 'marking'):
            _check_color(getattr(self, name), f'road.{name}')
        texels = (self.x_range[1] - self.x_range[0]) / self.texel
        across = 2.0 * self.half_width_total / self.texel
        if texels > 32000 or across > 32000:
            raise ValueError(f'road: texture of {texels:.0f} x {across:.0f} texels is too '
                             f'large (max 32000 per side): raise road.texel or shrink '
                             f'road.x_range / road.roadside')

    @property
    def half_width_forward(self) -> float:
        """
        Distance from the centre line to the forward side's outer edge line.

        Returns
        -------
        float
            Metres.

        """
        return 0.5 * self.median + self.lanes_forward * self.lane_width

    @property
    def half_width_backward(self) -> float:
        """
        Distance from the centre line to the backward side's outer edge line.

        Returns
        -------
        float
            Metres.

        """
        return 0.5 * self.median + self.lanes_backward * self.lane_width

    @property
    def half_width_total(self) -> float:
        """
        Largest distance from y = 0 to the end of the verge on either side.

        Returns
        -------
        float
            Metres.

        """
        return (max(self.half_width_forward, self.half_width_backward)
                + self.shoulder + self.roadside)

    def lane_center(self, direction: str, lane: int) -> float:
        """
        Return the y coordinate of a lane's centre line.

        Parameters
        ----------
        direction : str
            ``'forward'`` (+x, y < 0) or ``'backward'`` (-x, y > 0).
        lane : int
            0 = outermost lane of that direction.

        Returns
        -------
        float
            ``y`` in metres.

        Raises
        ------
        ValueError
            If the road has no such lane.

        """
        count = self.lanes_forward if direction == 'forward' else self.lanes_backward
        if direction not in DIRECTIONS or not 0 <= lane < count:
            raise ValueError(f'no lane {lane} in direction {direction!r} '
                             f'(the road has {count} lane(s) that way)')
        # Lane i's centre is (count - i - 0.5) lane widths beyond the median.
        offset = 0.5 * self.median + (count - lane - 0.5) * self.lane_width
        return -offset if direction == 'forward' else offset


@dataclass(frozen=True)
class VehicleSpec:
    """
    One vehicle driving along a lane.

    Its centre moves along ``x`` as ``x(t) = x0 + s * (v0 tau + a tau^2 / 2)``
    with ``tau = t - t0`` and ``s = +1`` forward, ``-1`` backward; with
    ``a < 0`` it stops at ``v = 0`` (it never reverses).

    Attributes
    ----------
    id : int
        Ground-truth id (unique in the scene).
    direction : str
        ``'forward'`` (+x) or ``'backward'`` (-x).
    lane : int
        Lane index within the direction (0 = outermost).
    speed_mps : float
        Speed ``v0`` at ``t0``, m/s.
    x0 : float
        Road x of the vehicle centre at time ``t0``.
    t0 : float
        Reference time in seconds (frame ``k`` is at ``t = k / fps``).
    accel_mps2 : float
        Constant acceleration along the direction of travel.
    kind : str
        ``'car'``, ``'van'``, ``'truck'``, ``'motorbike'`` or ``'toy'``.
    size : tuple of float or None
        ``(length, width, height)`` in metres; None: the kind's default.
    color : tuple of int or None
        Body colour BGR; None: from the palette by id.
    y_offset : float
        Lateral offset from the lane centre, metres (+ left).

    """

    id: int  # noqa: A003 - the scene-file key
    speed_mps: float
    x0: float
    direction: str = 'forward'
    lane: int = 0
    t0: float = 0.0
    accel_mps2: float = 0.0
    kind: str = 'car'
    size: tuple | None = None
    color: tuple | None = None
    y_offset: float = 0.0

    def __post_init__(self) -> None:
        """Validate the vehicle and fill in its size and colour."""
        where = f'vehicles[id={self.id}]'
        if not isinstance(self.id, int) or isinstance(self.id, bool) or self.id < 0:
            raise ValueError(f'vehicles: id must be a non-negative integer, got {self.id!r}')
        if self.direction not in DIRECTIONS:
            raise ValueError(f'{where}.direction: must be one of {DIRECTIONS}, '
                             f'got {self.direction!r}')
        _check_int(self.lane, 0, None, f'{where}.lane')
        _check_non_negative(self.speed_mps, f'{where}.speed_mps')
        for name in ('x0', 't0', 'accel_mps2', 'y_offset'):
            _check_finite(getattr(self, name), f'{where}.{name}')
        if self.kind not in VEHICLE_SIZES:
            raise ValueError(f'{where}.kind: must be one of {sorted(VEHICLE_SIZES)}, '
                             f'got {self.kind!r}')
        if self.size is None:
            object.__setattr__(self, 'size', VEHICLE_SIZES[self.kind])
        _check_vector(self.size, 3, f'{where}.size')
        for value in self.size:
            _check_positive(value, f'{where}.size')
        if self.color is None:
            object.__setattr__(self, 'color', PALETTE[self.id % len(PALETTE)])
        _check_color(self.color, f'{where}.color')

    @property
    def sign(self) -> float:
        """
        Direction of travel along x: +1 forward, -1 backward.

        Returns
        -------
        float
            Sign.

        """
        return 1.0 if self.direction == 'forward' else -1.0

    @property
    def heading_deg(self) -> float:
        """
        Direction of motion, degrees counter-clockwise from road +x.

        Returns
        -------
        float
            0 forward, 180 backward.

        """
        return 0.0 if self.direction == 'forward' else 180.0


@dataclass(frozen=True)
class SunSpec:
    """
    Directional light: Lambert shading of vehicle faces and cast shadows.

    Attributes
    ----------
    azimuth_deg : float
        Direction toward the sun, degrees counter-clockwise from road +x.
    elevation_deg : float
        Sun height above the horizon, degrees (5..90).
    ambient : float
        Light on faces turned away from the sun, 0..1.
    shadow : float
        Fraction of light removed inside a cast shadow, 0..1 (0: no shadow).

    """

    azimuth_deg: float = 135.0
    elevation_deg: float = 55.0
    ambient: float = 0.45
    shadow: float = 0.45

    def __post_init__(self) -> None:
        """Validate the sun block."""
        _check_finite(self.azimuth_deg, 'sun.azimuth_deg')
        _check_range(self.elevation_deg, 5.0, 90.0, 'sun.elevation_deg')
        _check_range(self.ambient, 0.0, 1.0, 'sun.ambient')
        _check_range(self.shadow, 0.0, 1.0, 'sun.shadow')

    @property
    def direction(self) -> tuple:
        """
        Return the unit vector toward the sun in the road frame.

        Returns
        -------
        tuple of float
            ``(cos e cos a, cos e sin a, sin e)``.

        """
        a, e = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))


@dataclass(frozen=True)
class EffectsSpec:
    """
    Image degradations applied after rendering (all off by default).

    Attributes
    ----------
    noise_std : float
        Standard deviation of additive Gaussian sensor noise, grey levels.
    brightness_drift : float
        Relative amplitude of a slow global gain change,
        ``g(t) = 1 + A sin(2 pi t / T)``.
    drift_period_s : float
        Period ``T`` of the drift, seconds.
    shake_px : float
        Standard deviation of the camera shake, pixels (a per-frame image
        translation; truth image positions include it).
    shake_corr_s : float
        Correlation time of the shake, seconds. 0: independent draws per
        frame; > 0: each axis is a stationary AR(1) process
        ``s_k = r s_(k-1) + sqrt(1 - r^2) shake_px e_k``, ``r = exp(-1 / (fps
        shake_corr_s))``, so the shake has std ``shake_px`` and lag-1
        correlation ``r``.
    motion_blur : int
        Number of sub-frame renders averaged over the shutter (1: none).
    shutter : float
        Exposure as a fraction of the frame interval, centred on the frame time.
    jpeg_quality : int or None
        Compress every frame with JPEG at this quality (None: no compression).

    """

    noise_std: float = 0.0
    brightness_drift: float = 0.0
    drift_period_s: float = 10.0
    shake_px: float = 0.0
    motion_blur: int = 1
    shutter: float = 0.5
    jpeg_quality: int | None = None
    shake_corr_s: float = 0.0

    def __post_init__(self) -> None:
        """Validate the effects block."""
        _check_range(self.shake_corr_s, 0.0, 3600.0, 'effects.shake_corr_s')
        _check_range(self.noise_std, 0.0, 100.0, 'effects.noise_std')
        _check_range(self.brightness_drift, 0.0, 0.9, 'effects.brightness_drift')
        _check_positive(self.drift_period_s, 'effects.drift_period_s')
        _check_range(self.shake_px, 0.0, 20.0, 'effects.shake_px')
        _check_int(self.motion_blur, 1, 32, 'effects.motion_blur')
        _check_range(self.shutter, 0.0, 1.0, 'effects.shutter')
        if self.jpeg_quality is not None and (
                not isinstance(self.jpeg_quality, int) or not 1 <= self.jpeg_quality <= 100):
            raise ValueError(f'effects.jpeg_quality: must be null or an integer in 1..100, '
                             f'got {self.jpeg_quality!r}')


@dataclass(frozen=True)
class SkySpec:
    """
    The sky above the horizon: a smooth gradient and drifting clouds.

    The sky is textureless (flat): its colour depends only on the elevation
    of the viewing ray, from ``horizon`` at 0 degrees to ``zenith`` at
    ``gradient_deg`` and above. Clouds are soft bright blobs in the image,
    drifting sideways at ``cloud_speed_px_s`` (the sky is at infinity: a fixed
    camera sees it move in the image only as the clouds move), drawn behind
    vehicles and trees.

    Attributes
    ----------
    horizon : tuple of int
        BGR colour at the horizon (also what distant ground fades into).
    zenith : tuple of int or None
        BGR colour at ``gradient_deg`` above the horizon; None: a flat sky
        of the ``horizon`` colour (the default look).
    gradient_deg : float
        Elevation over which the colour goes from horizon to zenith, degrees.
    clouds : int
        Number of clouds (0: none).
    cloud_size_px : float
        Typical radius (Gaussian sigma) of a cloud, image pixels.
    cloud_speed_px_s : float
        Drift speed of the clouds across the image, pixels per second.
    cloud_opacity : float
        Largest share of a cloud's colour over the sky, 0..1.
    cloud_color : tuple of int
        BGR colour of the clouds.

    """

    horizon: tuple = SKY_HORIZON
    zenith: tuple | None = None
    gradient_deg: float = 20.0
    clouds: int = 0
    cloud_size_px: float = 30.0
    cloud_speed_px_s: float = 4.0
    cloud_opacity: float = 0.5
    cloud_color: tuple = (245, 245, 245)

    def __post_init__(self) -> None:
        """Validate the sky block."""
        _check_color(self.horizon, 'sky.horizon')
        if self.zenith is not None:
            _check_color(self.zenith, 'sky.zenith')
        _check_range(self.gradient_deg, 1.0, 90.0, 'sky.gradient_deg')
        _check_int(self.clouds, 0, 64, 'sky.clouds')
        _check_range(self.cloud_size_px, 1.0, 1000.0, 'sky.cloud_size_px')
        _check_range(self.cloud_speed_px_s, -1000.0, 1000.0, 'sky.cloud_speed_px_s')
        _check_range(self.cloud_opacity, 0.0, 1.0, 'sky.cloud_opacity')
        _check_color(self.cloud_color, 'sky.cloud_color')

    @property
    def default(self) -> bool:
        """
        Tell whether the sky is the plain one of scenes without a sky block.

        Returns
        -------
        bool
            True for a flat sky of the default colour and no clouds.

        """
        return (self.zenith is None and tuple(self.horizon) == SKY_HORIZON
                and self.clouds == 0)


@dataclass(frozen=True)
class VegetationSpec:
    """
    Leafy vegetation beside the road: bushes on the verge and a tree line.

    On each side in ``sides``, a band of bushes on the ground starts
    ``offset_m`` beyond the shoulder's outer edge and is ``depth_m`` wide
    (``cover`` of it covered by clumps of foliage); at its outer edge stands a
    tree line up to ``height_m`` tall (a vertical wall of foliage with an
    uneven top; 0: bushes only). The foliage sways: its texture is displaced
    by ``sway_px * sin(2 pi sway_hz t + phi(p)) (cos th(p), sin th(p))``,
    a phase ``phi`` and a direction ``th`` (mostly horizontal) varying
    smoothly over ``sway_scale_px``; the road and the verge around the
    foliage stay still.

    Attributes
    ----------
    sides : tuple of str
        ``'forward'`` (the y < 0 side) and/or ``'backward'`` (y > 0); empty:
        no vegetation.
    offset_m, depth_m : float
        Gap from the shoulder to the band, and the band's width, metres.
    height_m : float
        Height of the tree line, metres (0: none).
    cover : float
        Share of the band covered by bushes, 0..1.
    color : tuple of int
        Mean BGR colour of the foliage.
    sway_px : float
        Amplitude of the sway, image pixels (0: still).
    sway_hz : float
        Frequency of the sway, Hz.
    sway_scale_px : float
        Correlation length of the sway's phase and direction, image pixels.

    """

    sides: tuple = ()
    offset_m: float = 1.0
    depth_m: float = 6.0
    height_m: float = 8.0
    cover: float = 0.6
    color: tuple = (45, 100, 60)
    sway_px: float = 1.5
    sway_hz: float = 0.7
    sway_scale_px: float = 60.0

    def __post_init__(self) -> None:
        """Validate the vegetation block."""
        if (not isinstance(self.sides, (tuple, list))
                or any(s not in SIDES for s in self.sides)
                or len(set(self.sides)) != len(self.sides)):
            raise ValueError(f'vegetation.sides: must be a list of distinct values of '
                             f'{SIDES}, got {self.sides!r}')
        object.__setattr__(self, 'sides', tuple(self.sides))
        _check_non_negative(self.offset_m, 'vegetation.offset_m')
        _check_range(self.depth_m, 0.1, 1000.0, 'vegetation.depth_m')
        _check_range(self.height_m, 0.0, 100.0, 'vegetation.height_m')
        _check_range(self.cover, 0.0, 1.0, 'vegetation.cover')
        _check_color(self.color, 'vegetation.color')
        _check_range(self.sway_px, 0.0, 20.0, 'vegetation.sway_px')
        _check_range(self.sway_hz, 0.0, 50.0, 'vegetation.sway_hz')
        _check_range(self.sway_scale_px, 4.0, 10000.0, 'vegetation.sway_scale_px')

    @property
    def swaying(self) -> bool:
        """
        Tell whether there is vegetation and it moves.

        Returns
        -------
        bool
            True with a side, ``sway_px > 0`` and ``sway_hz > 0``.

        """
        return bool(self.sides) and self.sway_px > 0.0 and self.sway_hz > 0.0


@dataclass(frozen=True)
class CloudShadowSpec:
    """
    The shadow of a cloud sweeping the scene: a large soft dark disc on the road.

    Its centre moves on the road plane as ``(x, y) = start + velocity t``;
    light is reduced by ``strength`` inside ``radius_m * (1 - softness)`` and
    smoothly less out to ``radius_m``. It darkens the ground and the vehicles
    (by the ground point behind each pixel), not the sky.

    Attributes
    ----------
    strength : float
        Fraction of light removed at the centre, 0..1 (0: no cloud shadow).
    radius_m : float
        Radius of the shadow, metres.
    softness : float
        Share of the radius over which the edge fades, 0..1.
    start : tuple of float
        Road ``(x, y)`` of the centre at t = 0, metres.
    velocity : tuple of float
        Road velocity ``(vx, vy)`` of the centre, m/s.

    """

    strength: float = 0.0
    radius_m: float = 20.0
    softness: float = 0.6
    start: tuple = (0.0, -40.0)
    velocity: tuple = (2.0, 6.0)

    def __post_init__(self) -> None:
        """Validate the cloud_shadow block."""
        _check_range(self.strength, 0.0, 1.0, 'cloud_shadow.strength')
        _check_range(self.radius_m, 0.01, 100000.0, 'cloud_shadow.radius_m')
        _check_range(self.softness, 0.0, 1.0, 'cloud_shadow.softness')
        _check_vector(self.start, 2, 'cloud_shadow.start')
        _check_vector(self.velocity, 2, 'cloud_shadow.velocity')


@dataclass(frozen=True)
class Scene:
    """
    A complete synthetic traffic scene.

    Attributes
    ----------
    name : str
        Scene name (written to the truth file).
    width, height : int
        Image size in pixels.
    fps : float
        Frame rate; frame ``k`` is at ``t = k / fps`` seconds.
    frames : int
        Number of frames.
    seed : int
        Seed of every random choice (textures, noise, shake).
    supersample : int
        Rendering is done at ``supersample`` times the resolution and
        area-averaged down, so sub-pixel motion is right.
    camera, road, sun, effects : dataclass
        See :class:`CameraSpec`, :class:`RoadSpec`, :class:`SunSpec`,
        :class:`EffectsSpec`.
    sky, vegetation, cloud_shadow : dataclass
        See :class:`SkySpec`, :class:`VegetationSpec`,
        :class:`CloudShadowSpec` (all off by default).
    vehicles : tuple of VehicleSpec
        The vehicles.

    """

    name: str = 'scene'
    width: int = 640
    height: int = 480
    fps: float = 30.0
    frames: int = 300
    seed: int = 0
    supersample: int = 3
    camera: CameraSpec = field(default_factory=CameraSpec)
    road: RoadSpec = field(default_factory=RoadSpec)
    sun: SunSpec = field(default_factory=SunSpec)
    effects: EffectsSpec = field(default_factory=EffectsSpec)
    vehicles: tuple = ()
    sky: SkySpec = field(default_factory=SkySpec)
    vegetation: VegetationSpec = field(default_factory=VegetationSpec)
    cloud_shadow: CloudShadowSpec = field(default_factory=CloudShadowSpec)

    def __post_init__(self) -> None:
        """Validate the scene and check its lanes and ids."""
        for name, low, high in (('width', 16, 8192), ('height', 16, 8192),
                                ('frames', 1, 10_000_000), ('supersample', 1, 8)):
            _check_int(getattr(self, name), low, high, name)
        _check_range(self.fps, 0.1, 1000.0, 'fps')
        _check_int(self.seed, 0, None, 'seed')
        ids = [v.id for v in self.vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError(f'vehicles: ids must be unique, got {sorted(ids)}')
        for vehicle in self.vehicles:
            try:
                self.road.lane_center(vehicle.direction, vehicle.lane)
            except ValueError as err:
                raise ValueError(f'vehicles[id={vehicle.id}]: {err}') from err
        if self.vegetation.height_m > 0.0:
            # A tree line between the camera and the road would hide vehicles
            # that are still drawn over it: it must stand beyond the camera.
            cam_y = self.camera.position[1]
            for side in self.vegetation.sides:
                wall = tree_line_y(self.road, self.vegetation, side)
                if (side == 'forward' and cam_y < wall) or (side == 'backward' and cam_y > wall):
                    raise ValueError(
                        f'vegetation.sides: the {side} tree line (y = {wall:g} m) stands '
                        f'between the camera (y = {cam_y:g} m) and the road; drop that side '
                        f'or set vegetation.height_m to 0')

    def with_overrides(self, **changes: Any) -> 'Scene':
        """
        Return a copy with some top-level fields replaced (validated again).

        Parameters
        ----------
        **changes
            Field names and new values (``frames=30``, ``seed=2``).

        Returns
        -------
        Scene
            The new scene.

        """
        return replace(self, **changes)


def vegetation_band(road: RoadSpec, vegetation: VegetationSpec, side: str) -> tuple:
    """
    Road ``y`` extent of the bush band on one side.

    Parameters
    ----------
    road : RoadSpec
        The road.
    vegetation : VegetationSpec
        The vegetation.
    side : str
        ``'forward'`` (y < 0) or ``'backward'`` (y > 0).

    Returns
    -------
    tuple of float
        ``(y_lo, y_hi)`` metres, ``y_lo < y_hi``.

    """
    if side == 'forward':
        inner = road.half_width_forward + road.shoulder + vegetation.offset_m
        return -(inner + vegetation.depth_m), -inner
    inner = road.half_width_backward + road.shoulder + vegetation.offset_m
    return inner, inner + vegetation.depth_m


def tree_line_y(road: RoadSpec, vegetation: VegetationSpec, side: str) -> float:
    """
    Road ``y`` of the tree line on one side (the outer edge of its band).

    Parameters
    ----------
    road : RoadSpec
        The road.
    vegetation : VegetationSpec
        The vegetation.
    side : str
        ``'forward'`` or ``'backward'``.

    Returns
    -------
    float
        ``y`` in metres.

    """
    lo, hi = vegetation_band(road, vegetation, side)
    return lo if side == 'forward' else hi


# ----------------------------------------------------------------- validation
def _check_finite(value: Any, name: str) -> None:
    """
    Refuse a value that is not a finite real number.

    Parameters
    ----------
    value : object
        Value to check.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is not a finite int or float.

    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f'{name}: must be a finite number, got {value!r}')


def _check_positive(value: Any, name: str) -> None:
    """
    Refuse a value that is not a finite number > 0.

    Parameters
    ----------
    value : object
        Value to check.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is not finite and positive.

    """
    _check_finite(value, name)
    if value <= 0:
        raise ValueError(f'{name}: must be positive, got {value!r}')


def _check_non_negative(value: Any, name: str) -> None:
    """
    Refuse a value that is not a finite number >= 0.

    Parameters
    ----------
    value : object
        Value to check.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is negative or not finite.

    """
    _check_finite(value, name)
    if value < 0:
        raise ValueError(f'{name}: must not be negative, got {value!r}')


def _check_range(value: Any, low: float, high: float, name: str) -> None:
    """
    Refuse a value outside ``[low, high]``.

    Parameters
    ----------
    value : object
        Value to check.
    low, high : float
        Inclusive bounds.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is not a finite number in range.

    """
    _check_finite(value, name)
    if not low <= value <= high:
        raise ValueError(f'{name}: must be in [{low}, {high}], got {value!r}')


def _check_int(value: Any, low: int, high: int | None, name: str) -> None:
    """
    Refuse anything but an integer (not a bool) in ``low..high``.

    Parameters
    ----------
    value : object
        Value to check.
    low : int
        Smallest value allowed.
    high : int or None
        Largest value allowed; None: no bound.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is not an integer in range.

    """
    if (not isinstance(value, int) or isinstance(value, bool) or value < low
            or (high is not None and value > high)):
        if high is not None:
            what = f'an integer in {low}..{high}'
        else:
            what = 'a non-negative integer' if low == 0 else f'an integer >= {low}'
        raise ValueError(f'{name}: must be {what}, got {value!r}')


def _check_vector(value: Any, size: int, name: str) -> None:
    """
    Refuse anything but a sequence of ``size`` finite numbers.

    Parameters
    ----------
    value : object
        Value to check.
    size : int
        Required length.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If the length is wrong or an element is not finite.

    """
    if not isinstance(value, (tuple, list)) or len(value) != size:
        raise ValueError(f'{name}: must be a list of {size} numbers, got {value!r}')
    for element in value:
        _check_finite(element, name)


def _check_color(value: Any, name: str) -> None:
    """
    Refuse anything but a BGR triple of integers 0..255.

    Parameters
    ----------
    value : object
        Value to check.
    name : str
        Name for the message.

    Raises
    ------
    ValueError
        If ``value`` is not three integers in 0..255.

    """
    if (not isinstance(value, (tuple, list)) or len(value) != 3
            or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                       for c in value)):
        raise ValueError(f'{name}: must be a BGR list of three integers 0..255, got {value!r}')


# ------------------------------------------------------------- dict <-> scene
def _build(cls: type, data: Any, where: str) -> Any:
    """
    Build a scene dataclass from a mapping, refusing unknown keys.

    Lists become tuples; nested blocks are built recursively by the caller.

    Parameters
    ----------
    cls : type
        The dataclass.
    data : Mapping
        Its fields.
    where : str
        Name of the block for messages.

    Returns
    -------
    object
        The instance.

    Raises
    ------
    ValueError
        If ``data`` is not a mapping, has unknown or missing keys, or a value
        is invalid.

    """
    if not isinstance(data, Mapping):
        raise ValueError(f'{where}: must be a mapping, got {type(data).__name__}')
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {unknown}; known: {sorted(names)}')
    values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
    # YAML writes 30 for 30.0: accept integers where a float field is declared.
    hints = typing.get_type_hints(cls)
    for key, value in values.items():
        if hints.get(key) is float and isinstance(value, int) and not isinstance(value, bool):
            values[key] = float(value)
    try:
        return cls(**values)
    except TypeError as err:
        raise ValueError(f'{where}: {err}') from err


def _vehicle_from_dict(data: Any, index: int) -> VehicleSpec:
    """
    Build a vehicle, accepting ``speed_kmh`` in place of ``speed_mps``.

    Parameters
    ----------
    data : Mapping
        Vehicle fields.
    index : int
        Position in the list, for messages.

    Returns
    -------
    VehicleSpec
        The vehicle.

    Raises
    ------
    ValueError
        If the block is invalid.

    """
    where = f'vehicles[{index}]'
    if not isinstance(data, Mapping):
        raise ValueError(f'{where}: must be a mapping, got {type(data).__name__}')
    data = dict(data)
    if 'speed_kmh' in data:
        if 'speed_mps' in data:
            raise ValueError(f'{where}: give speed_mps or speed_kmh, not both')
        kmh = data.pop('speed_kmh')
        _check_finite(kmh, f'{where}.speed_kmh')
        data['speed_mps'] = kmh / 3.6
    for key in ('id', 'speed_mps', 'x0'):
        if key not in data:
            raise ValueError(f'{where}: missing required key {key!r}')
    return _build(VehicleSpec, data, where)


def scene_from_dict(data: Any) -> Scene:
    """
    Build and validate a scene from a mapping (parsed YAML).

    Parameters
    ----------
    data : Mapping
        Scene fields; ``camera``, ``road``, ``sun``, ``effects``, ``sky``,
        ``vegetation``, ``cloud_shadow`` are mappings,
        ``vehicles`` a list of mappings (``speed_kmh`` may replace
        ``speed_mps``).

    Returns
    -------
    Scene
        The validated scene.

    Raises
    ------
    ValueError
        If a key is unknown or missing or a value is invalid; the message
        names the key.

    """
    if not isinstance(data, Mapping):
        raise ValueError(f'scene: must be a mapping, got {type(data).__name__}')
    data = dict(data)
    blocks = {'camera': CameraSpec, 'road': RoadSpec, 'sun': SunSpec, 'effects': EffectsSpec,
              'sky': SkySpec, 'vegetation': VegetationSpec, 'cloud_shadow': CloudShadowSpec}
    for key, cls in blocks.items():
        if key in data:
            data[key] = _build(cls, data[key] or {}, key)
    if 'vehicles' in data:
        vehicles = data['vehicles'] or []
        if not isinstance(vehicles, (list, tuple)):
            raise ValueError('vehicles: must be a list')
        data['vehicles'] = tuple(_vehicle_from_dict(v, i) for i, v in enumerate(vehicles))
    return _build(Scene, data, 'scene')


def scene_to_dict(scene: Scene) -> dict:
    """
    Convert a scene to plain YAML-ready types (the inverse of :func:`scene_from_dict`).

    Parameters
    ----------
    scene : Scene
        The scene.

    Returns
    -------
    dict
        Nested dicts, lists, numbers and strings.

    """
    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value
    return plain(asdict(scene))


def load_scene(path: str | Path) -> Scene:
    """
    Read a scene from a YAML file.

    Parameters
    ----------
    path : str or pathlib.Path
        The scene file.

    Returns
    -------
    Scene
        The validated scene.

    Raises
    ------
    ValueError
        If the file cannot be read or parsed, or the scene is invalid; the
        message names the file.

    """
    path = Path(path)
    data = load_yaml_file(path, 'scene file')
    try:
        return scene_from_dict(data)
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from err


def save_scene(scene: Scene, path: str | Path) -> None:
    """
    Write a scene as YAML (readable again by :func:`load_scene`).

    Parameters
    ----------
    scene : Scene
        The scene.
    path : str or pathlib.Path
        Output file.

    """
    Path(path).write_text(yaml.safe_dump(scene_to_dict(scene), sort_keys=False),
                          encoding='utf-8')
