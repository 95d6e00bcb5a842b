"""
The one parameter schema of the pipeline: names, defaults, ranges, validation.

Every tunable of flow, segmentation, blobs, tracking and speed is a
:class:`ParamSpec` in :data:`PARAMS`, named ``<group>.<name>``. The ROS nodes
declare exactly these (a ``ParameterDescriptor`` per spec), ``config/
vspeed.yaml`` holds their defaults and the ``estimate`` CLI reads the same file
with :func:`load_params_yaml`. Validation is one pure function,
:func:`validate_params`: it checks every value first and returns a new dict,
so an invalid update is rejected whole, never half-applied.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping

from vspeed_ros.core.flow.estimator import FLOW_METHODS
from vspeed_ros.core.flow.horn_schunck import HornSchunck, HornSchunckPyramid
from vspeed_ros.core.flow.lucas_kanade import LucasKanade, LucasKanadePyramid
from vspeed_ros.core.flow.opencv_methods import Dis, Farneback
from vspeed_ros.core.formats.text_files import load_yaml_file
from vspeed_ros.core.tracking.tracking import DEFAULT_ACCEL_NOISE_FOOTPRINTS, \
    DEFAULT_GATE_FOOTPRINTS, DEFAULT_MEAS_NOISE_FOOTPRINTS, DEFAULT_POINT_HEIGHT_FOOTPRINTS, \
    DEFAULT_STABLE_SIGMA

#: The flow method used when none is chosen.
DEFAULT_FLOW_METHOD = 'hs_pyramid'

# Option declarations of each flow method, by the name make_flow_estimator takes.
_FLOW_CLASSES = (HornSchunck, HornSchunckPyramid, LucasKanade, LucasKanadePyramid, Farneback,
                 Dis)
_FLOW_OPTIONS = {cls.name: cls.OPTIONS for cls in _FLOW_CLASSES if cls.name in FLOW_METHODS}

#: The groups, in pipeline order; every parameter name starts with one.
GROUPS = ('flow', 'segmentation', 'blobs', 'tracking', 'speed')


@dataclass(frozen=True)
class ParamSpec:
    """
    One pipeline parameter.

    Attributes
    ----------
    name : str
        Dotted name, ``<group>.<name>`` (``'flow.method'``).
    default : bool, int, float, str or tuple of float
        Default value; its Python type is the parameter's type (a tuple is a
        ROS double array).
    description : str
        What the parameter does, with its unit.
    min, max : float or None
        Inclusive range of a number, or of each element of an array.
    choices : tuple of str or None
        The allowed values of a string parameter.
    read_only : bool
        True when a running node cannot change it (it fixes buffer shapes or
        the meaning of state already held).

    """

    name: str
    default: Any
    description: str
    min: float | None = None  # noqa: A003 - the schema's field name
    max: float | None = None  # noqa: A003 - the schema's field name
    choices: tuple[str, ...] | None = None
    read_only: bool = False

    @property
    def group(self) -> str:
        """
        Return the group prefix of the name.

        Returns
        -------
        str
            ``'flow'`` for ``'flow.method'``.

        """
        return self.name.split('.', 1)[0]

    @property
    def kind(self) -> str:
        """
        Return the value type as a word: bool, int, float, str or float_array.

        Returns
        -------
        str
            The type every value of this parameter must have.

        """
        if isinstance(self.default, bool):
            return 'bool'
        if isinstance(self.default, int):
            return 'int'
        if isinstance(self.default, float):
            return 'float'
        if isinstance(self.default, str):
            return 'str'
        return 'float_array'


def _flow_specs() -> tuple[ParamSpec, ...]:
    """Return ``flow.<method>.<option>`` specs made from each flow method's OPTIONS."""
    specs = []
    for method, options in _FLOW_OPTIONS.items():
        for option, decl in options.items():
            specs.append(ParamSpec(
                f'flow.{method}.{option}', decl.kind(decl.default),
                f'{method} flow: {decl.doc}' + (' (odd)' if decl.odd else ''),
                min=decl.low, max=decl.high, choices=decl.choices))
    return tuple(specs)


PARAMS: tuple[ParamSpec, ...] = (
    # Optical flow (the seed's Horn-Schunck first; see docs/motion.md).
    ParamSpec('flow.method', DEFAULT_FLOW_METHOD,
              'Optical flow method between consecutive frames; its options are '
              'flow.<method>.<option>.', choices=tuple(_FLOW_OPTIONS)),
    ParamSpec('flow.scale', 1.0,
              'Compute the flow on the frames downscaled by this factor (0.5 halves each '
              'side), then upsample it to full size in full-resolution px/frame; 1: off.',
              min=0.1, max=1.0),
    *_flow_specs(),
    # Segmentation: threshold of |V|^2, median filter, morphology (the seed's steps).
    ParamSpec('segmentation.factor', 0.5,
              'Threshold on |V|^2 as a multiple of its running mean (the seed: 0.5).',
              min=0.0, max=1e3),
    ParamSpec('segmentation.floor', 0.25,
              'Lowest threshold on |V|^2, in (px/frame)^2 (keeps a static scene, '
              'whose mean is noise, from turning into motion).', min=0.0, max=1e6),
    ParamSpec('segmentation.low_factor', 1.0,
              'Hysteresis: a moving region extends over the connected pixels whose |V|^2 is '
              'at least this share of the threshold (above the floor); 1: off.',
              min=0.01, max=1.0),
    ParamSpec('segmentation.running_weight', 0.0,
              'Weight of the newest frame in an exponential running mean of |V|^2 '
              '(0: the mean over all frames so far, as the seed).', min=0.0, max=1.0),
    ParamSpec('segmentation.median_size', 5,
              'Median filter side applied to the motion mask, pixels (odd; 1: off).',
              min=1, max=31),
    ParamSpec('segmentation.close_size', 5,
              'Closing structuring element side, pixels (0 or 1: off).', min=0, max=51),
    ParamSpec('segmentation.open_size', 3,
              'Opening structuring element side, pixels (0 or 1: off).', min=0, max=51),
    ParamSpec('segmentation.refine_fraction', 0.0,
              'Half-maximum refinement: within each moving region keep the pixels whose '
              '|V| is at least this share of the region peak |V| (0.5: the half '
              'maximum, where the smoothed flow crosses the vehicle outline; 0: off).',
              min=0.0, max=0.99),
    ParamSpec('segmentation.refine_percentile', 90.0,
              'Percentile of |V| within a region taken as its peak for the refinement.',
              min=1.0, max=100.0),
    ParamSpec('segmentation.space', 'image',
              'Units of the motion threshold: road (with a calibration, the road speed '
              '|J V| / dt of each pixel against road_floor and road_factor, and |V|^2 '
              'against road_pixel_floor) or image (|V|^2 in (px/frame)^2, the seed). '
              'Without a calibration it is always image.', choices=('image', 'road')),
    ParamSpec('segmentation.road_floor', 5.0,
              'Road-unit threshold: lowest road speed counted as motion, in m/s.',
              min=0.0, max=1e3),
    ParamSpec('segmentation.road_factor', 0.0,
              'Road-unit threshold: a multiple of the running mean of the squared road '
              'speed of the pixels above road_pixel_floor (0: road_floor alone).',
              min=0.0, max=1e3),
    ParamSpec('segmentation.road_pixel_floor', 0.5,
              'Road-unit threshold: lowest |V|^2 counted as motion, in (px/frame)^2 (the '
              'flow noise floor; floor is not used in road units).', min=0.0, max=1e6),
    ParamSpec('segmentation.noise_factor', 0.0,
              'Background noise: a pixel moves only where |V|^2 is at least this multiple '
              'of its running median of |V|^2 (flow noise of textured or flickering '
              'background); 0: off.', min=0.0, max=1e3),
    ParamSpec('segmentation.noise_step', 0.02,
              'Step per frame of the per-pixel running median of |V|^2, in (px/frame)^2.',
              min=1e-6, max=1e3),
    # Motion evidence (the default mode; docs/motion.md, core/motion/motion_evidence.py).
    ParamSpec('segmentation.mode', 'evidence',
              'Motion mask from flow: evidence (the default: camera-motion compensation, '
              'per-pixel noise, background-model shapes confirmed by flow; it holds on '
              'real footage, see docs/motion.md) or seed (the dissertation: |V|^2 against '
              'its running mean, then the filters).',
              choices=('evidence', 'seed')),
    ParamSpec('segmentation.evidence.compensate', True,
              'Evidence: subtract the dominant camera motion (a similarity fitted by RANSAC '
              'to tracked corners) from the flow before thresholding.'),
    ParamSpec('segmentation.evidence.noise_k', 6.0,
              'Evidence: a pixel moves where its squared residual flow is at least this '
              'multiple of its own running median (swaying trees, flicker); 0: off.',
              min=0.0, max=1e3),
    ParamSpec('segmentation.evidence.noise_frames', 50.0,
              'Evidence: time constant of the per-pixel running median, in frames.',
              min=1.0, max=1e5),
    ParamSpec('segmentation.evidence.floor', 0.04,
              'Evidence: lowest squared residual flow counted as motion, in (px/frame)^2.',
              min=0.0, max=1e6),
    ParamSpec('segmentation.evidence.background', True,
              'Evidence: take the shape of moving regions from a MOG2 background model '
              '(exposure compensated) where the flow confirms motion; false: flow alone, on '
              'textured pixels.'),
    ParamSpec('segmentation.evidence.background_history', 500,
              'Evidence: frames of history of the background model.', min=1, max=100_000),
    ParamSpec('segmentation.evidence.background_var', 16.0,
              'Evidence: squared Mahalanobis distance from the background model above '
              'which a pixel is foreground (MOG2 varThreshold).', min=1.0, max=1e4),
    ParamSpec('segmentation.evidence.background_width', 0,
              'Evidence: a frame at least twice this wide, in pixels, is modelled by the '
              'background model downscaled by the integer factor k = width // '
              'background_width (pixel-area mean, variance bounds / k^2; docs/motion.md); '
              '0: always at full size.', min=0, max=100_000),
    ParamSpec('segmentation.evidence.selective', False,
              'Evidence: the background model learns the still scene, not the vehicles, '
              'where the last frame held moving regions (slow vehicles and lanes of '
              'look-alike vehicles never become background; off by default: on real '
              'footage it locks false regions in, docs/motion.md).'),
    ParamSpec('segmentation.evidence.dwell_factor', 0.0,
              'Evidence: the background model learns at most at 1 / (dwell_factor D), D '
              'the longest time in frames a pixel stays covered by a moving region (its '
              'length along its motion over its image speed), so a slow vehicle (a toy, a '
              "queue) never becomes background; 0, the default: the model's own schedule.",
              min=0.0, max=1e4),
    ParamSpec('segmentation.evidence.confidence', 3.0,
              'Evidence without a background model: flow counts only where the image '
              'texture (smaller structure-tensor eigenvalue) is at least this multiple of '
              'the image noise variance; 0: everywhere.', min=0.0, max=1e4),
    ParamSpec('segmentation.evidence.refine_fraction', 0.5,
              'Evidence: within each moving region keep the pixels whose residual flow is '
              'at least this share of the region peak (0: off).', min=0.0, max=0.99),
    ParamSpec('segmentation.evidence.reset_px', 4.0,
              'Evidence: a camera motion larger than this at the image corners, in '
              'px/frame, that most tracked corners follow, resets the noise and '
              'background models (a PTZ move).', min=0.01, max=1e4),
    # Blob analysis.
    ParamSpec('blobs.min_area', 40,
              'Smallest blob kept, in pixels.', min=1, max=10_000_000),
    ParamSpec('blobs.max_area', 1_000_000,
              'Largest blob kept, in pixels.', min=1, max=100_000_000),
    ParamSpec('blobs.roi', (),
              'Region of interest polygon in pixels as u1, v1, u2, v2, ... '
              '(at least 3 points; empty: the whole image). Blobs cut by it are '
              'tracked but not measured.', min=-1e5, max=1e5),
    # Tracking: Kalman constant velocity on the road + Hungarian assignment.
    ParamSpec('tracking.measure_point', 'centroid_at_height',
              'Image point of a blob mapped to the road: centroid_at_height (the '
              'centroid on the plane z = point_height_m, the default), bottom_centre '
              '(ground contact of the box) or centroid (the seed, on z = 0).',
              choices=('bottom_centre', 'centroid', 'centroid_at_height')),
    ParamSpec('tracking.point_height_m', 0.0,
              'Height above the road of a vehicle centroid, for centroid_at_height, in '
              'metres (a car: about 0.7); 0, the default: point_height_footprints times '
              "each track's footprint (scale-free: 1:20 toys, cars and trucks alike).",
              min=0.0, max=10.0),
    ParamSpec('tracking.point_height_footprints', DEFAULT_POINT_HEIGHT_FOOTPRINTS,
              "Height of the centroid for centroid_at_height, in footprints (a track's "
              'running footprint size on the road, from its blobs: the side of a square '
              'of its road area), when point_height_m is 0.', min=0.0, max=10.0),
    ParamSpec('tracking.min_hits', 3,
              'Consecutive associated frames before a track is born (gets an id).',
              min=1, max=100),
    ParamSpec('tracking.max_coast_s', 0.5,
              'A track without a blob for longer than this dies, in seconds.',
              min=0.0, max=60.0),
    ParamSpec('tracking.gate', 0.0,
              'Largest distance from the predicted position a blob may be '
              'associated at, in road units (metres, or pixels without calibration); '
              "0: gate_footprints times the track's footprint.",
              min=0.0, max=1e6),
    ParamSpec('tracking.gate_footprints', DEFAULT_GATE_FOOTPRINTS,
              "Association gate in footprints (the track's running footprint size on "
              'the road), when gate is 0: the same default holds for toy cars and trucks.',
              min=1e-3, max=1e3),
    ParamSpec('tracking.min_iou', 0.3,
              'A blob whose box overlaps the predicted box of a track at least this much '
              '(intersection over union) may be associated beyond the gate.',
              min=0.0, max=1.0),
    ParamSpec('tracking.accel_noise', 0.0,
              'Kalman process noise: white acceleration spectral density, in road '
              'units^2 per s^3; 0: accel_noise_footprints times the square of the '
              "track's footprint.", min=0.0, max=1e4),
    ParamSpec('tracking.accel_noise_footprints', DEFAULT_ACCEL_NOISE_FOOTPRINTS,
              'Kalman process noise in footprints^2 per s^3, when accel_noise is 0.',
              min=1e-6, max=1e4),
    ParamSpec('tracking.meas_noise', 0.0,
              'Kalman measurement noise (standard deviation) of a road position, '
              "in road units; 0: meas_noise_footprints times the track's footprint.",
              min=0.0, max=1e4),
    ParamSpec('tracking.meas_noise_footprints', DEFAULT_MEAS_NOISE_FOOTPRINTS,
              'Kalman measurement noise in footprints, when meas_noise is 0.',
              min=1e-6, max=10.0),
    ParamSpec('tracking.iou_weight', 1.0,
              'Weight of (1 - box overlap) in the assignment cost beside the '
              'normalised distance.', min=0.0, max=100.0),
    ParamSpec('tracking.lateral_accel_noise', 0.0,
              'Kalman process noise across the heading (a lane change): white '
              'acceleration spectral density, in road units^2 per s^3; 0: the same as '
              'along it (isotropic).', min=0.0, max=1e4),
    ParamSpec('tracking.gate_sigma', 0.0,
              'Mahalanobis association gate: a blob is associated only within this '
              'many standard deviations of the Kalman innovation covariance (0: off).',
              min=0.0, max=100.0),
    ParamSpec('tracking.meas_noise_px', 0.0,
              'Kalman measurement noise of the image point, in pixels, mapped to the '
              'road through the calibration (large along the view in the far field) and '
              'added to meas_noise; 0: off.', min=0.0, max=1e3),
    ParamSpec('tracking.stable_sigma', DEFAULT_STABLE_SIGMA,
              'The live speed of a track is stable (vehicles field stable = 1) once its '
              'standard deviation is under this share of the speed (or of one footprint '
              'per second for a slow vehicle); it turns unstable again above 1.5 times that.',
              min=1e-4, max=10.0),
    ParamSpec('tracking.live_method', 'window',
              'Smoother of the live speed: window (a line fit of the last second of '
              'measured positions, outliers refitted out) or rts (fixed-lag '
              'Rauch-Tung-Striebel on the Kalman filter).', choices=('window', 'rts')),
    ParamSpec('tracking.stitch_s', 2.0,
              'A lost vehicle waits this long, in seconds, for a new track that starts '
              'where it would be by then, moving the same way, to continue it (same id, '
              'one report entry); it is reported after that. 0: off.',
              min=0.0, max=60.0),
    ParamSpec('tracking.confirm_whole', True,
              'A track gets its id (is reported) only once one of its blobs was whole, '
              'not cut by the image border or the region of interest: a vehicle only '
              'ever seen partly is not measured.'),
    ParamSpec('tracking.confirm_travel', 0.5,
              'A track gets its id only once it is this many footprints (its running '
              'footprint size) from where it started (with confirm_whole: from where its '
              'blob was first whole, since a cut blob moves as its cut does): ghosts, '
              'flicker and the edge of a parked car do not travel. 0: off.',
              min=0.0, max=100.0),
    ParamSpec('tracking.backward_reset_s', 1.0,
              'A stamp this many seconds before the last one is a jump back (a bag '
              'restarted): every track is ended and tracking restarts. Smaller '
              'backward steps and duplicates are dropped and counted.',
              min=0.0, max=1e6),
    # Speed over the well-measured span.
    ParamSpec('speed.method', 'auto',
              'Per-vehicle speed: fit (robust Theil-Sen line of position against '
              'time), path (the seed: distance / time) or auto (fit unless the '
              'track is not straight).', choices=('auto', 'fit', 'path')),
    ParamSpec('speed.min_measured_frames', 5,
              'Fewest well-measured frames a vehicle needs for a speed.', min=2, max=10000),
    ParamSpec('speed.min_duration_s', 0.2,
              'Shortest well-measured time span a vehicle needs for a speed, in seconds.',
              min=0.0, max=1e4),
)

# The flow option declaration behind each flow.<method>.<option> parameter.
_FLOW_DECLS = {f'flow.{method}.{option}': decl for method, options in _FLOW_OPTIONS.items()
               for option, decl in options.items()}

# Integer parameters that must be odd (window sides).
_ODD = ('segmentation.median_size',)

#: The specs by name.
PARAMS_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in PARAMS}


def default_params() -> dict[str, Any]:
    """
    Return the default value of every parameter.

    Returns
    -------
    dict
        ``{name: default}`` for every spec of :data:`PARAMS`.

    """
    return {spec.name: spec.default for spec in PARAMS}


def _check_number(spec: ParamSpec, value: float, what: str) -> None:
    if not math.isfinite(value):
        raise ValueError(f'parameter {spec.name}: {what} {value!r} is not finite')
    if spec.min is not None and value < spec.min:
        raise ValueError(f'parameter {spec.name}: {what} {value!r} is below the minimum '
                         f'{spec.min}')
    if spec.max is not None and value > spec.max:
        raise ValueError(f'parameter {spec.name}: {what} {value!r} is above the maximum '
                         f'{spec.max}')


def _coerce(spec: ParamSpec, value: Any) -> Any:
    """Return ``value`` converted to the spec's type, or raise ValueError."""
    kind = spec.kind
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ValueError(f'parameter {spec.name}: expected true or false, got {value!r}')
        return value
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f'parameter {spec.name}: expected an integer, got {value!r}')
        _check_number(spec, value, 'value')
        return int(value)
    if kind == 'float':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'parameter {spec.name}: expected a number, got {value!r}')
        _check_number(spec, float(value), 'value')
        return float(value)
    if kind == 'str':
        if not isinstance(value, str):
            raise ValueError(f'parameter {spec.name}: expected a string, got {value!r}')
        if spec.choices is not None and value not in spec.choices:
            raise ValueError(f'parameter {spec.name}: {value!r} is not one of '
                             f'{", ".join(spec.choices)}')
        return value
    # float_array
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ValueError(f'parameter {spec.name}: expected a list of numbers, got {value!r}')
    items = list(value)
    for item in items:
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise ValueError(f'parameter {spec.name}: expected a list of numbers, '
                             f'got element {item!r}')
        _check_number(spec, float(item), 'element')
    return tuple(float(item) for item in items)


def _check_together(values: Mapping[str, Any]) -> None:
    """Raise ValueError where parameters contradict each other."""
    if values['blobs.min_area'] > values['blobs.max_area']:
        raise ValueError(f'parameter blobs.min_area: {values["blobs.min_area"]} is larger '
                         f'than blobs.max_area {values["blobs.max_area"]}')
    roi = values['blobs.roi']
    if roi and (len(roi) % 2 or len(roi) < 6):
        raise ValueError(f'parameter blobs.roi: needs an even number of at least 6 values '
                         f'(3 points u, v), got {len(roi)}')
    for name in _ODD:
        if values[name] % 2 == 0:
            raise ValueError(f'parameter {name}: must be odd, got {values[name]}')


def validate_params(values: Mapping[str, Any],
                    base: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """
    Validate parameter values and return the complete, converted set.

    Parameters
    ----------
    values : mapping
        ``{name: value}`` of the parameters to set (any subset of
        :data:`PARAMS`).
    base : mapping, optional
        The values the update applies to (a node's current set); the
        defaults when omitted.

    Returns
    -------
    dict
        A new dict with every parameter: ``base`` updated with ``values``,
        each converted to its type (ints to floats where a float is expected,
        lists to tuples).

    Raises
    ------
    ValueError
        Naming the parameter and what is wrong: an unknown name, a wrong
        type, a value out of range or not among the choices, or parameters
        that contradict each other. Nothing is applied then.

    """
    result = dict(default_params() if base is None else base)
    for name, value in values.items():
        spec = PARAMS_BY_NAME.get(name)
        if spec is None:
            raise ValueError(f'parameter {name}: unknown (known groups: {", ".join(GROUPS)})')
        result[name] = _coerce(spec, value)
        if name in _FLOW_DECLS:
            # The flow method's own check (odd windows and the like).
            result[name] = _FLOW_DECLS[name].check(name, result[name])
    missing = [spec.name for spec in PARAMS if spec.name not in result]
    if missing:
        raise ValueError(f'parameter {missing[0]}: missing from the base values')
    _check_together(result)
    return result


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return nested ``{a: {b: 1}}`` as ``{'a.b': 1}``."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def params_from_ros_yaml(document: Any, source: str = 'parameters') -> dict[str, Any]:
    """
    Return the pipeline parameters of a parsed ROS 2 parameter file.

    Parameters
    ----------
    document : object
        The parsed YAML: ``{node_name: {'ros__parameters': {...}}, ...}``
        (``/**`` as the node name matches every node). Parameters may be
        nested (``flow: {method: ...}``) or dotted (``flow.method: ...``).
        Every node section is merged; keys outside the pipeline groups (a
        node's own ``use_sim_time``, topics, ...) are ignored.
    source : str
        What to call the document in error messages (its path).

    Returns
    -------
    dict
        Validated values of every parameter, defaults where not given.

    Raises
    ------
    ValueError
        When the layout is not a ROS parameter file or a value is invalid.

    """
    if not isinstance(document, Mapping):
        raise ValueError(f'{source}: not a ROS parameter file (expected a mapping of node '
                         f'names to ros__parameters)')
    given: dict[str, Any] = {}
    sections = 0
    for node, section in document.items():
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ValueError(f'{source}: section {node!r} has no ros__parameters')
        params = section['ros__parameters'] or {}
        if not isinstance(params, Mapping):
            raise ValueError(f'{source}: ros__parameters of {node!r} is not a mapping')
        sections += 1
        for name, value in _flatten(params).items():
            if name.split('.', 1)[0] in GROUPS:
                given[name] = value
    if sections == 0:
        raise ValueError(f'{source}: no ros__parameters section')
    try:
        return validate_params(given)
    except ValueError as err:
        raise ValueError(f'{source}: {err}') from err


def load_params_yaml(path: str | Path) -> dict[str, Any]:
    """
    Read a ROS 2 parameter file (the layout of ``config/vspeed.yaml``).

    Parameters
    ----------
    path : str or pathlib.Path
        The YAML file.

    Returns
    -------
    dict
        Validated values of every parameter, defaults where not given.

    Raises
    ------
    ValueError
        Naming the file: unreadable, not YAML, not a parameter file, or an
        invalid value.

    """
    path = Path(path)
    document = load_yaml_file(path, 'parameter file')
    return params_from_ros_yaml(document, str(path))


def group_options(values: Mapping[str, Any], group: str) -> dict[str, Any]:
    """
    Return one group's values with the prefix removed.

    Parameters
    ----------
    values : mapping
        Validated parameters.
    group : str
        A group of :data:`GROUPS`.

    Returns
    -------
    dict
        ``{'method': ..., 'alpha': ...}`` for ``group='flow'``.

    """
    prefix = group + '.'
    return {name[len(prefix):]: value for name, value in values.items()
            if name.startswith(prefix)}
