"""
Input checks and the RGB-to-intensity conversion shared by every flow method.

Every estimator works on float32 intensity images on a 0..1 scale, the
convention of the seed's "Color Space Conversion" block followed by its
single-precision optical-flow block: uint8 images are divided by 255, uint16
by 65535, float images are taken as they are (they are expected on 0..1).
"""

import numpy as np

# ITU-R BT.601 luma weights, the seed's RGB-to-intensity block:
# Y = 0.299 R + 0.587 G + 0.114 B. Images arrive in OpenCV's BGR order.
BT601_BGR = np.array([0.114, 0.587, 0.299], dtype=np.float32)

_INTEGER_SCALE = {np.dtype(np.uint8): 1.0 / 255.0, np.dtype(np.uint16): 1.0 / 65535.0}
_FLOAT_TYPES = (np.dtype(np.float32), np.dtype(np.float64))


def to_intensity(image: np.ndarray, name: str = 'image') -> np.ndarray:
    """
    Convert a mono or BGR image to a float32 intensity image on 0..1.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` mono, ``(H, W, 1)`` mono or ``(H, W, 3)`` BGR image of
        dtype uint8, uint16, float32 or float64.
    name : str
        Name of the input used in error messages.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` float32 C-contiguous intensity,
        ``Y = 0.299 R + 0.587 G + 0.114 B`` (ITU-R BT.601) for colour input.

    Raises
    ------
    ValueError
        If the input is not an array, is empty, has the wrong shape or
        dtype, or holds NaN or infinite values.

    """
    if not isinstance(image, np.ndarray):
        raise ValueError(f'{name}: expected a numpy array, got {type(image).__name__}')
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f'{name}: expected shape (H, W) or (H, W, 3), got {image.shape}')
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError(f'{name}: image is empty or smaller than 2x2 (shape {image.shape})')
    dtype = image.dtype
    if dtype in _INTEGER_SCALE:
        scale = np.float32(_INTEGER_SCALE[dtype])
        if image.ndim == 2:
            # One pass: convert and scale to 0..1.
            return np.multiply(image, scale, dtype=np.float32)
        data = image.astype(np.float32)
    elif dtype in _FLOAT_TYPES:
        scale = None
        data = image.astype(np.float32, copy=False)
        if not np.isfinite(data).all():
            raise ValueError(f'{name}: image contains NaN or infinite values')
    else:
        raise ValueError(f'{name}: unsupported dtype {dtype} '
                         '(expected uint8, uint16, float32 or float64)')
    if data.ndim == 3:
        # Y = B*0.114 + G*0.587 + R*0.299 (BT.601), one pass over the pixels.
        data = data @ BT601_BGR
    if scale is not None:
        data = data * scale
    return np.ascontiguousarray(data, dtype=np.float32)


def validate_pair(prev: np.ndarray, next_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Check two frames and convert both to intensity.

    Parameters
    ----------
    prev, next_ : numpy.ndarray
        The earlier and the later frame, see :func:`to_intensity`.

    Returns
    -------
    tuple of numpy.ndarray
        The two ``(H, W)`` float32 intensity images.

    Raises
    ------
    ValueError
        If either frame is invalid or their sizes differ.

    """
    first = to_intensity(prev, 'prev')
    second = to_intensity(next_, 'next')
    if first.shape != second.shape:
        raise ValueError(f'prev and next differ in size: {first.shape[::-1]} vs '
                         f'{second.shape[::-1]} (W, H)')
    return first, second


def validate_flow(flow: np.ndarray, name: str = 'flow') -> np.ndarray:
    """
    Check a flow field.

    Parameters
    ----------
    flow : numpy.ndarray
        ``(H, W, 2)`` flow, ``u`` (along columns) then ``v`` (along rows).
        NaN marks invalid pixels and is allowed.
    name : str
        Name of the input used in error messages.

    Returns
    -------
    numpy.ndarray
        The flow as float32.

    Raises
    ------
    ValueError
        If the shape or dtype is wrong, the field is empty or holds
        infinite values.

    """
    if not isinstance(flow, np.ndarray):
        raise ValueError(f'{name}: expected a numpy array, got {type(flow).__name__}')
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f'{name}: expected shape (H, W, 2), got {flow.shape}')
    if flow.shape[0] == 0 or flow.shape[1] == 0:
        raise ValueError(f'{name}: flow field is empty (shape {flow.shape})')
    if flow.dtype.kind != 'f':
        raise ValueError(f'{name}: expected a float array, got dtype {flow.dtype}')
    flow = flow.astype(np.float32, copy=False)
    if np.isinf(flow).any():
        raise ValueError(f'{name}: flow contains infinite values')
    return flow
