"""
Malformed ``sensor_msgs/Image`` messages for the fault-injection tests, each with its cause.

Every message is built from a small valid frame with one thing wrong, so a
decoder that reads it must refuse it; :func:`enormous` declares 2^31 x 2^31
pixels over a few bytes, which a decoder that allocates before checking
would try to hold.
"""

from sensor_msgs.msg import Image

#: Width, height of the valid frames the malformed ones start from.
WIDTH, HEIGHT = 8, 6


def image(encoding: str = 'mono8', width: int = WIDTH, height: int = HEIGHT,
          step: int | None = None, data: bytes | None = None, fill: int = 0) -> Image:
    """
    Build an Image message field by field (no consistency checks).

    Parameters
    ----------
    encoding : str
        The declared encoding.
    width, height : int
        Declared size.
    step : int, optional
        Declared row length in bytes; default ``width`` (one byte per pixel).
    data : bytes, optional
        The payload; default ``step * height`` bytes of ``fill``.
    fill : int
        Byte value of the default payload.

    Returns
    -------
    sensor_msgs.msg.Image
        The message, as declared.

    """
    msg = Image()
    msg.encoding = encoding
    msg.width, msg.height = width, height
    msg.step = width if step is None else step
    msg.data = bytes([fill]) * (msg.step * height) if data is None else data
    return msg


def enormous() -> Image:
    """
    Return an image declaring 2^31 x 2^31 mono8 pixels over 16 bytes.

    Returns
    -------
    sensor_msgs.msg.Image
        The message.

    """
    return image(width=2 ** 31, height=2 ** 31, step=2 ** 31, data=bytes(16))


def malformed() -> dict[str, Image]:
    """
    Return one malformed image per cause, keyed by the cause.

    Returns
    -------
    dict
        ``{cause: message}``.

    """
    return {
        'data_short': image(data=bytes(WIDTH * HEIGHT - 1)),
        'data_long': image(data=bytes(WIDTH * HEIGHT + 5)),
        'empty_data': image(data=b''),
        'step_short': image('bgr8', step=WIDTH, data=bytes(WIDTH * HEIGHT)),
        'unknown_encoding': image('yuv_unheard_of'),
        'empty_encoding': image(''),
        'mismatched_encoding': image('mono16', step=WIDTH, data=bytes(WIDTH * HEIGHT)),
        'zero_width': image(width=0, step=0, data=b''),
        'zero_height': image(height=0, data=b''),
        'enormous': enormous(),
    }
