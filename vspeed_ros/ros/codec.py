"""
The one codec between ROS messages and numpy: images, tables, camera info.

No cv_bridge: ``sensor_msgs/Image`` <-> ``numpy.ndarray`` honouring
``encoding``, ``step`` (row padding) and ``is_bigendian``;
``sensor_msgs/CompressedImage`` -> BGR through ``cv2.imdecode``; structured
numpy tables (:data:`vspeed_ros.core.formats.tables.BLOB_DTYPE`,
:data:`~vspeed_ros.core.formats.tables.VEHICLE_DTYPE`, any other) <->
``sensor_msgs/PointCloud2`` with one point per row and one ``PointField`` per
dtype field; a calibration file -> ``sensor_msgs/CameraInfo``.

The decoders only read attributes (``height``, ``width``, ``encoding``,
``step``, ``data``...), so they work on rclpy messages and on the messages
``rosbags`` deserialises alike. Message classes are imported only by the
functions that build messages, so importing this module never loads rclpy.
"""

import array
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vspeed_ros.core.formats.text_files import load_yaml_file

#: Largest image (width * height) a decoder accepts unless told otherwise.
DEFAULT_MAX_PIXELS = 50_000_000

#: Supported ``sensor_msgs/Image`` encodings: name -> (element dtype, channels).
ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    'mono8': (np.dtype(np.uint8), 1),
    'bgr8': (np.dtype(np.uint8), 3),
    'rgb8': (np.dtype(np.uint8), 3),
    'mono16': (np.dtype(np.uint16), 1),
    '32FC1': (np.dtype(np.float32), 1),
    '32FC2': (np.dtype(np.float32), 2),
}
#: Encodings of camera frames (``image_raw``): the ones a flow can be computed on.
CAMERA_ENCODINGS: tuple[str, ...] = ('mono8', 'bgr8', 'rgb8', 'mono16')
# Where a generated rclpy message keeps its uint8[] ``data`` (an array.array('B')).
_DATA_SLOT = '_data'

# sensor_msgs/PointField datatype constants <-> numpy element types.
_POINTFIELD_TYPES: dict[int, np.dtype] = {
    1: np.dtype(np.int8), 2: np.dtype(np.uint8),
    3: np.dtype(np.int16), 4: np.dtype(np.uint16),
    5: np.dtype(np.int32), 6: np.dtype(np.uint32),
    7: np.dtype(np.float32), 8: np.dtype(np.float64),
}
_NUMPY_TO_POINTFIELD: dict[str, int] = {dt.str[1:]: code for code, dt in _POINTFIELD_TYPES.items()}


class ImageDecodeError(ValueError):
    """An image message that cannot be turned into an array (the reason is the message)."""


def _bytes_per_pixel(encoding: str) -> int:
    """
    Return the bytes of one pixel of a supported encoding.

    Parameters
    ----------
    encoding : str
        A key of :data:`ENCODINGS`.

    Returns
    -------
    int
        Element size times channels.

    """
    dtype, channels = ENCODINGS[encoding]
    return dtype.itemsize * channels


def image_to_numpy(msg: Any, *, max_pixels: int = DEFAULT_MAX_PIXELS,
                   encodings: tuple[str, ...] | None = None, copy: bool = True) -> np.ndarray:
    """
    Decode a ``sensor_msgs/Image`` into a numpy array.

    Parameters
    ----------
    msg : sensor_msgs.msg.Image
        Or any object with the same attributes (a rosbags message).
    max_pixels : int, optional
        Largest ``width * height`` accepted, checked before any allocation.
    encodings : tuple of str, optional
        The encodings this input accepts (default: all of :data:`ENCODINGS`);
        :data:`CAMERA_ENCODINGS` for camera frames.
    copy : bool, optional
        False: return a view of ``msg.data`` where its layout is already the
        array's (native byte order, no row padding), which saves a copy (a
        1280x720 32FC2 flow: 7.4 MB, 0.6 - 1.2 ms); the array then shares
        the message's memory (writing to it changes the message).

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` uint8 for mono8, ``(H, W, 3)`` uint8 for bgr8 and rgb8
        (channel order as given: see :func:`to_bgr`), ``(H, W)`` uint16 for
        mono16, ``(H, W)`` float32 for 32FC1, ``(H, W, 2)`` float32 for
        32FC2. Native byte order, C-contiguous, owning its memory (with
        ``copy``, the default).

    Raises
    ------
    ImageDecodeError
        Unknown or not accepted encoding, zero size, too many pixels,
        ``step`` shorter than a row, or ``len(data) != step * height``.

    """
    encoding = str(msg.encoding)
    accepted = ENCODINGS if encodings is None else encodings
    if encoding not in ENCODINGS or encoding not in accepted:
        raise ImageDecodeError(
            f'unsupported image encoding {encoding!r} (supported: {", ".join(accepted)})')
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageDecodeError(f'image has zero size ({width}x{height})')
    if height * width > max_pixels:
        raise ImageDecodeError(
            f'image of {width}x{height} pixels exceeds max_pixels={max_pixels}')
    dtype, channels = ENCODINGS[encoding]
    row_bytes = width * dtype.itemsize * channels
    if step < row_bytes:
        raise ImageDecodeError(
            f'step {step} is shorter than a row of {width} {encoding} pixels ({row_bytes} bytes)')
    if len(msg.data) != step * height:
        raise ImageDecodeError(
            f'data has {len(msg.data)} bytes, expected step*height = {step}*{height}')
    buffer = np.frombuffer(msg.data, dtype=np.uint8)
    # Row r starts at byte r*step; only its first width*bpp bytes are pixels.
    rows = buffer.reshape(height, step)[:, :row_bytes]
    element = dtype.newbyteorder('>' if msg.is_bigendian else '<')
    pixels = np.ascontiguousarray(rows).view(element)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape).astype(dtype, copy=copy)


def numpy_to_image(arr: np.ndarray, encoding: str, header: Any = None) -> Any:
    """
    Encode a numpy array as a ``sensor_msgs/Image``.

    Parameters
    ----------
    arr : numpy.ndarray
        Shape and dtype as :func:`image_to_numpy` returns for ``encoding``.
    encoding : str
        A key of :data:`ENCODINGS`.
    header : std_msgs.msg.Header, optional
        Copied into the message (stamp and frame_id of the source image).

    Returns
    -------
    sensor_msgs.msg.Image
        Little-endian, unpadded (``step = width * bytes per pixel``).

    Raises
    ------
    ValueError
        Unknown encoding, or an array whose dtype or shape does not fit it.

    """
    from sensor_msgs.msg import Image

    if encoding not in ENCODINGS:
        raise ValueError(
            f'unsupported image encoding {encoding!r} (supported: {", ".join(ENCODINGS)})')
    dtype, channels = ENCODINGS[encoding]
    arr = np.asarray(arr)
    expected_ndim = 2 if channels == 1 else 3
    if arr.dtype.base.newbyteorder('=') != dtype or arr.ndim != expected_ndim \
            or (channels > 1 and arr.shape[2] != channels) or arr.size == 0:
        raise ValueError(
            f'array of dtype {arr.dtype} and shape {arr.shape} cannot be encoded as '
            f'{encoding} (needs {dtype} with {channels} channel(s))')
    little = np.ascontiguousarray(arr, dtype=dtype.newbyteorder('<'))
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1]) * _bytes_per_pixel(encoding)
    # One copy, into the array.array('B') the message keeps. Through bytes and the
    # generated setter it took two (the setter copies even an array.array unless
    # ROS_PYTHON_CHECK_FIELDS is set): 1.0 ms more for a 1280x720 32FC2 flow.
    data = array.array('B')
    data.frombytes(little.reshape(-1).view(np.uint8))
    if _DATA_SLOT in getattr(type(msg), '__slots__', ()):
        setattr(msg, _DATA_SLOT, data)
    else:
        msg.data = data
    return msg


def to_uint8(image: np.ndarray, encoding: str) -> np.ndarray:
    """
    Return a decoded camera frame as 8-bit mono or BGR, for the motion evidence.

    Parameters
    ----------
    image : numpy.ndarray
        As :func:`image_to_numpy` returns.
    encoding : str
        Its encoding: mono8, bgr8, rgb8 or mono16.

    Returns
    -------
    numpy.ndarray
        The input itself for mono8 and bgr8, else :func:`to_bgr` of it.

    """
    return image if encoding in ('mono8', 'bgr8') else to_bgr(image, encoding)


def to_bgr(image: np.ndarray, encoding: str) -> np.ndarray:
    """
    Return an 8-bit BGR view of a decoded image, for display and overlays.

    Parameters
    ----------
    image : numpy.ndarray
        As :func:`image_to_numpy` returns.
    encoding : str
        Its encoding: mono8, bgr8, rgb8 or mono16 (scaled by 1/256).

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` uint8 BGR (the input itself for bgr8).

    Raises
    ------
    ValueError
        For float encodings, which have no natural colour rendering.

    """
    if encoding == 'bgr8':
        return image
    if encoding == 'rgb8':
        return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if encoding == 'mono8':
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if encoding == 'mono16':
        # 16 -> 8 bits: keep the high byte.
        return cv2.cvtColor((image >> 8).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    raise ValueError(f'encoding {encoding!r} has no BGR rendering')


def compressed_to_numpy(msg: Any, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> np.ndarray:
    """
    Decode a ``sensor_msgs/CompressedImage`` (JPEG, PNG, ...) into BGR.

    Parameters
    ----------
    msg : sensor_msgs.msg.CompressedImage
        Or any object with ``format`` and ``data``.
    max_pixels : int, optional
        Largest decoded ``width * height`` accepted.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` uint8 BGR image.

    Raises
    ------
    ImageDecodeError
        Empty data, data OpenCV cannot decode, or too many pixels.

    """
    if len(msg.data) == 0:
        raise ImageDecodeError('compressed image has no data')
    image = cv2.imdecode(np.frombuffer(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ImageDecodeError(f'cannot decode compressed image (format {msg.format!r})')
    if image.shape[0] * image.shape[1] > max_pixels:
        raise ImageDecodeError(
            f'image of {image.shape[1]}x{image.shape[0]} pixels exceeds max_pixels={max_pixels}')
    return image


def numpy_to_compressed(image: np.ndarray, header: Any = None, fmt: str = 'jpeg') -> Any:
    """
    Encode a BGR or mono8 image as a ``sensor_msgs/CompressedImage``.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W, 3)`` BGR or ``(H, W)`` mono uint8 image.
    header : std_msgs.msg.Header, optional
        Copied into the message.
    fmt : str, optional
        ``'jpeg'`` or ``'png'``.

    Returns
    -------
    sensor_msgs.msg.CompressedImage
        The encoded image.

    Raises
    ------
    ValueError
        Unknown format or an image OpenCV cannot encode.

    """
    from sensor_msgs.msg import CompressedImage

    extensions = {'jpeg': '.jpg', 'png': '.png'}
    if fmt not in extensions:
        raise ValueError(f'unsupported compressed format {fmt!r} (jpeg or png)')
    ok, encoded = cv2.imencode(extensions[fmt], image)
    if not ok:
        raise ValueError(f'cannot encode image of shape {image.shape} as {fmt}')
    msg = CompressedImage()
    if header is not None:
        msg.header = header
    msg.format = fmt
    msg.data = encoded.tobytes()
    return msg


def cloud_fields(dtype: np.dtype) -> list[tuple[str, int, int, int]]:
    """
    Return the ``PointField`` layout of a structured dtype.

    Parameters
    ----------
    dtype : numpy.dtype
        Structured dtype whose fields are scalars or 1-D sub-arrays of
        int8..uint32, float32 or float64.

    Returns
    -------
    list of tuple
        ``(name, offset, datatype, count)`` per field, in dtype order.

    Raises
    ------
    ValueError
        Not a structured dtype, or a field type PointField cannot hold.

    """
    if dtype.names is None:
        raise ValueError(f'dtype {dtype} is not structured: a table needs named fields')
    fields = []
    for name in dtype.names:
        field_dtype, offset = dtype.fields[name][:2]
        base, shape = field_dtype.base, field_dtype.shape
        code = _NUMPY_TO_POINTFIELD.get(base.newbyteorder('<').str[1:])
        if code is None or len(shape) > 1:
            raise ValueError(f'field {name!r} of type {field_dtype} has no PointField datatype')
        fields.append((name, int(offset), code, int(shape[0]) if shape else 1))
    return fields


def table_to_cloud(table: np.ndarray, header: Any) -> Any:
    """
    Encode a structured table as a ``sensor_msgs/PointCloud2``.

    Parameters
    ----------
    table : numpy.ndarray
        1-D structured array (for example of ``BLOB_DTYPE`` or
        ``VEHICLE_DTYPE``); may be empty.
    header : std_msgs.msg.Header
        Stamp and frame_id of the image the table came from.

    Returns
    -------
    sensor_msgs.msg.PointCloud2
        One point per row (``height`` 1, ``width`` = rows), one PointField
        per dtype field in order, little-endian, ``is_dense`` True.

    Raises
    ------
    ValueError
        Not a 1-D structured array, or a field PointField cannot hold.

    """
    from sensor_msgs.msg import PointCloud2, PointField

    table = np.asarray(table)
    if table.ndim != 1:
        raise ValueError(f'a table must be 1-D, got shape {table.shape}')
    little = table.dtype.newbyteorder('<')
    fields = cloud_fields(little)
    data = np.ascontiguousarray(table, dtype=little)
    msg = PointCloud2()
    msg.header = header
    msg.height, msg.width = 1, int(table.shape[0])
    msg.fields = [PointField(name=name, offset=offset, datatype=code, count=count)
                  for name, offset, code, count in fields]
    msg.is_bigendian = False
    msg.point_step = little.itemsize
    msg.row_step = little.itemsize * int(table.shape[0])
    msg.data = data.tobytes()
    msg.is_dense = True
    return msg


def cloud_to_table(msg: Any, dtype: np.dtype) -> np.ndarray:
    """
    Decode a ``sensor_msgs/PointCloud2`` table into a structured array.

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2
        As :func:`table_to_cloud` writes it (any padding and endianness).
    dtype : numpy.dtype
        The expected row layout: the cloud must carry exactly its fields,
        in order, with the same types and counts.

    Returns
    -------
    numpy.ndarray
        ``(height * width,)`` array of ``dtype``, owning its memory.

    Raises
    ------
    ValueError
        Fields that do not match ``dtype``, or data of the wrong size.

    """
    dtype = np.dtype(dtype)
    expected = cloud_fields(dtype)
    got = [(f.name, int(f.datatype), int(f.count) or 1) for f in msg.fields]
    want = [(name, code, count) for name, _, code, count in expected]
    if got != want:
        raise ValueError(f'PointCloud2 fields {got} do not match the table layout {want}')
    n_points = int(msg.height) * int(msg.width)
    point_step = int(msg.point_step)
    order = '>' if msg.is_bigendian else '<'
    formats = []
    for field in msg.fields:
        base = _POINTFIELD_TYPES[int(field.datatype)].newbyteorder(order)
        formats.append((base, (int(field.count),)) if int(field.count) > 1 else base)
    offsets = [int(f.offset) for f in msg.fields]
    try:
        wire = np.dtype({'names': list(dtype.names), 'formats': formats,
                         'offsets': offsets, 'itemsize': point_step})
    except ValueError as err:
        raise ValueError(f'PointCloud2 field offsets {offsets} do not fit point_step '
                         f'{point_step}: {err}') from err
    row_step = int(msg.row_step)
    if row_step < point_step * int(msg.width) or len(msg.data) != row_step * int(msg.height):
        raise ValueError(f'PointCloud2 data has {len(msg.data)} bytes, expected '
                         f'row_step*height = {row_step}*{msg.height} with '
                         f'row_step >= point_step*width = {point_step}*{msg.width}')
    buffer = np.frombuffer(msg.data, dtype=np.uint8)
    rows = buffer.reshape(int(msg.height), row_step)[:, :point_step * int(msg.width)]
    wire_rows = np.ascontiguousarray(rows).view(wire).reshape(n_points)
    table = np.empty(n_points, dtype=dtype)
    for name in dtype.names:
        table[name] = wire_rows[name]
    return table


def _load_calibration_mapping(cal: Any) -> Mapping:
    """
    Return a calibration as a mapping in the calibration-file layout.

    Parameters
    ----------
    cal : str, pathlib.Path, Mapping or object
        A YAML file path, its parsed content, or an object with a
        ``to_dict()`` method returning that layout.

    Returns
    -------
    Mapping
        The calibration-file keys.

    Raises
    ------
    ValueError
        Unreadable file or not a mapping.

    """
    if isinstance(cal, (str, Path)):
        cal = load_yaml_file(cal, 'calibration file')
    elif not isinstance(cal, Mapping) and hasattr(cal, 'to_dict'):
        cal = cal.to_dict()
    if not isinstance(cal, Mapping):
        raise ValueError(f'calibration must be a mapping, got {type(cal).__name__}')
    return cal


def _matrix(cal: Mapping, key: str, size: int | None) -> list[float] | None:
    """
    Read a ``{rows, cols, data}`` (or flat list) matrix of a calibration file.

    Parameters
    ----------
    cal : Mapping
        The calibration.
    key : str
        The matrix key.
    size : int or None
        Required number of elements, or None for any.

    Returns
    -------
    list of float or None
        The row-major elements, or None when the key is absent.

    Raises
    ------
    ValueError
        Wrong number of elements or non-finite values.

    """
    value = cal.get(key)
    if value is None:
        return None
    data = value.get('data') if isinstance(value, Mapping) else value
    try:
        flat = [float(x) for x in np.asarray(data, dtype=float).ravel()]
    except (TypeError, ValueError) as err:
        raise ValueError(f'calibration {key} is not numeric: {err}') from err
    if (size is not None and len(flat) != size) or not np.all(np.isfinite(flat)):
        raise ValueError(f'calibration {key} must hold {size} finite numbers, got {flat}')
    return flat


def camera_info_fields(cal: Any) -> dict:
    """
    Compute the ``sensor_msgs/CameraInfo`` fields of a calibration (ROS-free).

    Parameters
    ----------
    cal : str, pathlib.Path, Mapping or object
        Calibration file path, its parsed YAML, or an object with
        ``to_dict()`` giving that layout (see DESIGN.md).

    Returns
    -------
    dict
        ``width``, ``height``, ``distortion_model``, ``d`` (list), ``k``
        (9), ``r`` (9, identity unless ``rectification_matrix`` is given),
        ``p`` (12, ``[K | 0]`` unless ``projection_matrix`` is given).

    Raises
    ------
    ValueError
        Missing image size or camera matrix, or malformed matrices.

    """
    cal = _load_calibration_mapping(cal)
    try:
        width, height = int(cal['image_width']), int(cal['image_height'])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f'calibration needs integer image_width and image_height: {err}') \
            from err
    k = _matrix(cal, 'camera_matrix', 9)
    if k is None:
        raise ValueError('calibration has no camera_matrix: camera_info needs intrinsics')
    d = _matrix(cal, 'distortion_coefficients', None) or []
    r = _matrix(cal, 'rectification_matrix', 9) or [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    p = _matrix(cal, 'projection_matrix', 12)
    if p is None:
        # P = [K | 0] for a monocular camera.
        p = k[0:3] + [0.0] + k[3:6] + [0.0] + k[6:9] + [0.0]
    model = str(cal.get('distortion_model') or 'plumb_bob')
    return {'width': width, 'height': height, 'distortion_model': model,
            'd': d, 'k': k, 'r': r, 'p': p}


def camera_info_from_calibration(cal: Any, header: Any) -> Any:
    """
    Build a ``sensor_msgs/CameraInfo`` from a calibration.

    Parameters
    ----------
    cal : str, pathlib.Path, Mapping or object
        See :func:`camera_info_fields`.
    header : std_msgs.msg.Header
        Stamp and frame_id (those of the matching image).

    Returns
    -------
    sensor_msgs.msg.CameraInfo
        Size, distortion model, D, K, R and P filled in.

    Raises
    ------
    ValueError
        As :func:`camera_info_fields`.

    """
    from sensor_msgs.msg import CameraInfo

    fields = camera_info_fields(cal)
    msg = CameraInfo()
    msg.header = header
    msg.width, msg.height = fields['width'], fields['height']
    msg.distortion_model = fields['distortion_model']
    msg.d = fields['d']
    msg.k = fields['k']
    msg.r = fields['r']
    msg.p = fields['p']
    return msg


def stamp_to_seconds(stamp: Any) -> float:
    """
    Convert a ``builtin_interfaces/Time`` to seconds.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        Or any object with ``sec`` and ``nanosec``.

    Returns
    -------
    float
        ``sec + nanosec * 1e-9``.

    """
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def seconds_to_stamp(seconds: float) -> Any:
    """
    Convert seconds to a ``builtin_interfaces/Time``.

    Parameters
    ----------
    seconds : float
        Non-negative time in seconds.

    Returns
    -------
    builtin_interfaces.msg.Time
        Rounded to the nearest nanosecond.

    Raises
    ------
    ValueError
        Negative or non-finite time.

    """
    from builtin_interfaces.msg import Time

    if not np.isfinite(seconds) or seconds < 0:
        raise ValueError(f'time stamp must be finite and non-negative, got {seconds}')
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)
