"""
A corpus of bad video files for the fault-injection tests, each made from a known good one.

Every builder writes one file into a folder and returns its path; the good
clips are small (64x48, a few frames) and frame ``k`` is a flat grey of
level ``20 k`` so a test can tell which frames came through. :data:`VFR_TIMES`
are the presentation times written into :func:`variable_frame_rate`.
"""

from fractions import Fraction
from pathlib import Path
import struct

import av
import cv2
import numpy as np

#: Size and frame count of the good clips.
WIDTH, HEIGHT, FRAMES, FPS = 64, 48, 12, 25.0
#: Presentation times (s) of the variable-frame-rate clip: gaps of 20 ms to 0.3 s.
VFR_TIMES = (0.0, 0.04, 0.06, 0.1, 0.4, 0.42, 0.5, 0.7, 0.72, 0.76, 1.06, 1.1)


def level_frame(k: int, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """
    Return frame ``k`` of a good clip: BGR, flat grey ``20 k`` plus a bright square.

    Parameters
    ----------
    k : int
        Frame number.
    width, height : int
        Size.

    Returns
    -------
    numpy.ndarray
        ``(height, width, 3)`` uint8.

    """
    image = np.full((height, width, 3), 20 * (k % 12), np.uint8)
    image[4:12, 4 + 2 * k:12 + 2 * k] = 250
    return image


def mjpg_avi(path: Path, frames: int = FRAMES) -> Path:
    """Write a good MJPG AVI (OpenCV's writer) and return its path."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), FPS, (WIDTH, HEIGHT))
    for k in range(frames):
        writer.write(level_frame(k))
    writer.release()
    return path


def pyav_clip(path: Path, codec: str, times: tuple[float, ...] | None = None,
              size: tuple[int, int] = (WIDTH, HEIGHT), frames: int = FRAMES,
              fmt: str | None = None, pix_fmt: str = 'yuv420p') -> Path:
    """
    Write a clip with PyAV, each frame at a given presentation time.

    Parameters
    ----------
    path : pathlib.Path
        Output file (its suffix picks the container unless ``fmt``).
    codec : str
        Encoder (``'libx264'``, ``'mpeg2video'``, ``'rawvideo'``...).
    times : tuple of float, optional
        Presentation time of each frame, s (default ``k / FPS``); written
        as ``pts = round(t / time_base)`` with a 1/90000 s time base.
    size : tuple of int
        ``(width, height)``.
    frames : int
        Frame count when ``times`` is not given.
    fmt : str, optional
        Container format name.
    pix_fmt : str
        Pixel format of the stream.

    Returns
    -------
    pathlib.Path
        The path.

    """
    # Constant rate: pts = k in the codec's 1/fps time base; given times: a
    # 1/90000 s time base (MPEG-2 only accepts its standard rates: give no times).
    base = Fraction(1, int(FPS)) if times is None else Fraction(1, 90000)
    times = tuple(k / FPS for k in range(frames)) if times is None else times
    with av.open(str(path), 'w', format=fmt) as container:
        stream = container.add_stream(codec, rate=int(FPS))
        stream.width, stream.height = size
        stream.pix_fmt = pix_fmt
        stream.codec_context.time_base = base
        if codec == 'libx264':
            stream.options = {'bf': '0'}
        for k, t in enumerate(times):
            frame = av.VideoFrame.from_ndarray(level_frame(k, *size), format='bgr24')
            frame.pts = round(t / base)
            frame.time_base = base
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def variable_frame_rate(folder: Path) -> Path:
    """Write an H.264 MP4 whose frames are at :data:`VFR_TIMES`."""
    return pyav_clip(folder / 'vfr.mp4', 'libx264', times=VFR_TIMES)


def zero_bytes(folder: Path) -> Path:
    """Write an empty ``.mp4``."""
    path = folder / 'zero.mp4'
    path.write_bytes(b'')
    return path


def truncated_mp4(folder: Path) -> Path:
    """Write an H.264 MP4 cut in the middle (its index, at the end, is lost)."""
    good = pyav_clip(folder / 'good.mp4', 'libx264')
    data = good.read_bytes()
    path = folder / 'truncated.mp4'
    path.write_bytes(data[:len(data) // 2])
    good.unlink()
    return path


def truncated_avi(folder: Path) -> Path:
    """Write an MJPG AVI cut in the middle of a frame (the first frames are whole)."""
    good = mjpg_avi(folder / 'good.avi', frames=60)
    data = good.read_bytes()
    path = folder / 'truncated.avi'
    path.write_bytes(data[:int(len(data) * 0.6)])
    good.unlink()
    return path


def _patch_avi_header(data: bytearray, width: int, height: int, fourcc: bytes | None) -> None:
    """Set the size (``avih``, ``strf``) and optionally the codec (``strh``, ``strf``)."""
    avih = data.index(b'avih') + 8
    struct.pack_into('<II', data, avih + 32, width, height)
    strf = data.index(b'strf') + 8
    struct.pack_into('<ii', data, strf + 4, width, height)
    if fourcc is not None:
        strh = data.index(b'strh') + 8
        data[strh + 4:strh + 8] = fourcc
        data[strf + 16:strf + 20] = fourcc


def huge_header(folder: Path) -> Path:
    """Write an uncompressed AVI whose header claims 100000x100000 pixels."""
    good = pyav_clip(folder / 'good_raw.avi', 'rawvideo', pix_fmt='bgr24')
    data = bytearray(good.read_bytes())
    _patch_avi_header(data, 100000, 100000, None)
    path = folder / 'huge_header.avi'
    path.write_bytes(bytes(data))
    good.unlink()
    return path


def wrong_fourcc(folder: Path) -> Path:
    """Write an MJPG AVI that says it is H.264 (``H264`` in ``strh`` and ``strf``)."""
    good = mjpg_avi(folder / 'good.avi')
    data = bytearray(good.read_bytes())
    _patch_avi_header(data, WIDTH, HEIGHT, b'H264')
    path = folder / 'wrong_fourcc.avi'
    path.write_bytes(bytes(data))
    good.unlink()
    return path


def changing_size(folder: Path) -> Path:
    """
    Write an MPEG-TS whose frames change size: 6 at 64x48, then 6 at 96x72.

    MPEG-TS files can be joined byte by byte, so the clip is two encodes one
    after the other (the second one's times start again at 0).
    """
    first = pyav_clip(folder / 'a.ts', 'mpeg2video', frames=6, fmt='mpegts')
    second = pyav_clip(folder / 'b.ts', 'mpeg2video', frames=6, size=(96, 72), fmt='mpegts')
    path = folder / 'changing_size.ts'
    path.write_bytes(first.read_bytes() + second.read_bytes())
    first.unlink()
    second.unlink()
    return path


#: name -> builder(folder) of the bad files.
CORPUS = {
    'zero_bytes': zero_bytes,
    'truncated_mp4': truncated_mp4,
    'truncated_avi': truncated_avi,
    'huge_header': huge_header,
    'wrong_fourcc': wrong_fourcc,
    'changing_size': changing_size,
    'variable_frame_rate': variable_frame_rate,
}
