"""
Frame sources (ROS-free): video files, image directories, V4L2 devices, streams.

Every source yields :class:`vspeed_ros.core.intake.frame.Frame` objects with a
strictly increasing ``stamp`` and ``index`` and never yields the same frame
twice. Time stamps:

- video file: the presentation time of the frame (PyAV: ``pts * time_base``
  of the stream, decode times for AVI, which stores none; OpenCV:
  ``CAP_PROP_POS_MSEC``) when it is valid (finite, non-negative,
  increasing), else ``index / fps``; when looping, each pass is shifted by
  the duration of the previous passes.
- image directory or glob: ``index / fps`` (files in natural sort order).
- V4L2 device and RTSP/HTTP stream: the capture time (``time.time()`` when
  the read returned), since a live camera's own clock is not comparable
  across reconnects.

Video files and streams are decoded in a child process
(:mod:`vspeed_ros.core.intake.decoder`), by PyAV or, as a fallback, OpenCV, so a
decoder that crashes on a bad input cannot take this process with it: a file
ends with a :class:`~vspeed_ros.core.intake.decoder.DecoderCrash` naming the frame,
a stream reconnects. V4L2 devices and image folders are read by OpenCV in
this process.

Live sources reconnect with exponential backoff when the stream goes down;
while they are down, :attr:`FrameSource.connected` is False. Errors are
:class:`SourceError` (a ``ValueError``) with a message naming the source.
"""

from collections.abc import Callable, Iterator
import glob
import math
from pathlib import Path
import re
import threading
import time
from typing import Any

import cv2
import numpy as np

from vspeed_ros.core.intake.decoder import BACKENDS, DecoderError, DecoderProcess, \
    RTSP_TRANSPORTS, SourceError, start_ahead
from vspeed_ros.core.intake.frame import Frame

#: File name suffixes read as images by :class:`ImageSequenceSource`.
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm', '.ppm', '.webp')
#: File name suffixes of videos (used to find the video of a directory).
VIDEO_SUFFIXES = ('.mp4', '.avi', '.mkv', '.mov', '.webm', '.mpg', '.mpeg', '.m4v', '.wmv')
#: URL schemes opened by :class:`StreamSource` (through FFmpeg).
STREAM_SCHEMES = ('rtsp', 'rtsps', 'rtmp', 'http', 'https', 'udp', 'tcp', 'srt')
#: Frame rate assumed when a file does not state a usable one.
DEFAULT_FPS = 30.0
#: Largest frame (width * height) a source yields unless told otherwise.
DEFAULT_MAX_PIXELS = 50_000_000


class FrameSource:
    """
    Base of all sources: counters shared with diagnostics, and stopping.

    Attributes
    ----------
    name : str
        The source as given (path, URL, device).
    live : bool
        True for devices and streams (capture-time stamps, reconnects).
    fps : float
        Nominal frame rate (file header, or the rate given for images).
    connected : bool
        False while a live source is down.
    frames_read : int
        Frames yielded so far.
    dropped : int
        Frames that could not be read or decoded, or were too large.
    reconnects : int
        Successful re-openings of a live source after it went down.
    resolution_changes : int
        Times the frame size changed (after a reconnect, typically).
    last_error : str
        The most recent problem, '' when none.

    """

    live = False

    def __init__(self, name: str, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> None:
        if max_pixels <= 0:
            raise SourceError(f'source {name}: max_pixels must be positive, got {max_pixels}')
        self.name = name
        self.max_pixels = int(max_pixels)
        self.fps = DEFAULT_FPS
        self.connected = True
        self.frames_read = 0
        self.dropped = 0
        self.reconnects = 0
        self.resolution_changes = 0
        self.last_error = ''
        self._shape: tuple[int, ...] | None = None
        self._stop = threading.Event()

    def __iter__(self) -> Iterator[Frame]:
        """
        Iterate over the frames (see :meth:`frames`).

        Returns
        -------
        Iterator[Frame]
            The frames of this source.

        """
        return self.frames()

    def frames(self) -> Iterator[Frame]:
        """
        Yield the frames of this source.

        Returns
        -------
        Iterator[Frame]
            Frames with strictly increasing stamps and indices.

        """
        raise NotImplementedError

    def stop(self) -> None:
        """Ask the iteration to end soon (thread-safe; interrupts backoff waits)."""
        self._stop.set()

    def wait(self, seconds: float) -> bool:
        """
        Sleep up to ``seconds``, waking early when :meth:`stop` is called.

        Parameters
        ----------
        seconds : float
            Longest wait.

        Returns
        -------
        bool
            True when stopping was requested.

        """
        return self._stop.wait(max(0.0, seconds))

    @property
    def stopped(self) -> bool:
        """
        Tell whether :meth:`stop` was called.

        Returns
        -------
        bool
            True once stopping was requested.

        """
        return self._stop.is_set()

    def _accept(self, image: np.ndarray | None) -> bool:
        """
        Check a read image: present, non-empty and within ``max_pixels``.

        Parameters
        ----------
        image : numpy.ndarray or None
            What the reader returned.

        Returns
        -------
        bool
            True when the image may be yielded; otherwise it is counted in
            :attr:`dropped` and :attr:`last_error` says why.

        """
        if image is None or image.size == 0:
            self.dropped += 1
            self.last_error = f'source {self.name}: empty or unreadable frame'
            return False
        if image.shape[0] * image.shape[1] > self.max_pixels:
            self.dropped += 1
            self.last_error = (f'source {self.name}: frame of {image.shape[1]}x{image.shape[0]} '
                               f'pixels exceeds max_pixels={self.max_pixels}')
            return False
        if self._shape is not None and image.shape != self._shape:
            self.resolution_changes += 1
        self._shape = image.shape
        return True


def _check_range(name: str, start_frame: int, end_frame: int) -> None:
    """
    Validate a ``[start_frame, end_frame)`` selection.

    Parameters
    ----------
    name : str
        The source, for the message.
    start_frame : int
        First frame index yielded (>= 0).
    end_frame : int
        Index the source stops before; -1 for the end of the input.

    Raises
    ------
    SourceError
        Negative start, or an end that is not after the start.

    """
    if start_frame < 0:
        raise SourceError(f'source {name}: start_frame must be >= 0, got {start_frame}')
    if end_frame != -1 and end_frame <= start_frame:
        raise SourceError(f'source {name}: end_frame {end_frame} must be -1 or greater than '
                          f'start_frame {start_frame}')


class VideoFileSource(FrameSource):
    """
    Frames of a video file, decoded in a child process (see :mod:`.decoder`).

    A decoder that crashes on a bad file takes only its child process with
    it: the iteration raises :class:`~vspeed_ros.core.intake.decoder.DecoderCrash`
    (a :class:`SourceError`) naming the file, the frame and the signal, after
    every frame before it was yielded.

    Parameters
    ----------
    path : str or pathlib.Path
        The video file.
    loop : bool, optional
        Start again at ``start_frame`` after the last frame.
    start_frame : int, optional
        Index of the first frame yielded.
    end_frame : int, optional
        Stop before this frame index (exclusive); -1 reads to the end.
    fps : float, optional
        Frame rate to use instead of the header's (0 = the header's, or
        :data:`DEFAULT_FPS` when the header has none).
    max_pixels : int, optional
        Larger frames are dropped and counted.
    decoder : str, optional
        ``'pyav'`` (PyAV, the default) or ``'opencv'`` (``cv2.VideoCapture``,
        the fallback); both run in the child process.

    Attributes
    ----------
    frame_count : int
        Frames the header announces (0 when it does not say).

    Raises
    ------
    SourceError
        Missing file, a file the decoder cannot open or that has no frames,
        a bad frame range or decoder, or a decoder crash while probing.

    """

    def __init__(self, path: str | Path, *, loop: bool = False, start_frame: int = 0,
                 end_frame: int = -1, fps: float = 0.0,
                 max_pixels: int = DEFAULT_MAX_PIXELS, decoder: str = 'pyav') -> None:
        super().__init__(str(path), max_pixels=max_pixels)
        _check_range(self.name, start_frame, end_frame)
        if decoder not in BACKENDS:
            raise SourceError(f'video file {path}: decoder must be one of '
                              f'{", ".join(BACKENDS)}, got {decoder!r}')
        if not Path(path).is_file():
            raise SourceError(f'video file {path}: no such file')
        self.path = Path(path)
        self.decoder = decoder
        self.loop = loop
        self.start_frame = start_frame
        self.end_frame = end_frame
        # Probe: open the file and decode up to its first frame; the first pass
        # goes on from there (one child process, not two).
        process = self._start()
        try:
            header = process.wait_open()
            first = process.read()
        except BaseException:
            process.close()
            raise
        if first is None:
            process.close()
            if start_frame > 0 and not process.end_message:
                raise SourceError(f'video file {path}: start_frame {start_frame} is beyond '
                                  f'its last frame ({process.next_index - 1})')
            raise SourceError(f'video file {path}: has no readable frames'
                              + (f' ({process.end_message})' if process.end_message else ''))
        self._pending: tuple[DecoderProcess, tuple] | None = (process, first)
        #: Process id of the decoder child of the current pass.
        self.decoder_pid = process.pid
        self._drop_reason = ''
        header_fps = header.get('fps', 0.0)
        self.frame_count = int(header.get('frame_count', 0))
        if fps > 0:
            self.fps = float(fps)
        elif math.isfinite(header_fps) and 0 < header_fps <= 1000:
            self.fps = float(header_fps)

    def _start(self) -> DecoderProcess:
        """Start a decoder child at ``start_frame``."""
        return DecoderProcess(str(self.path), backend=self.decoder,
                              start_frame=self.start_frame, max_pixels=self.max_pixels)

    def close(self) -> None:
        """Stop the decoder child kept from the probe (iteration not started)."""
        if self._pending is not None:
            self._pending[0].close()
            self._pending = None

    def _one_pass(self) -> Iterator[tuple[np.ndarray | None, int, float]]:
        """
        Read the selected frames once.

        Returns
        -------
        Iterator[tuple]
            ``(image or None, file frame index, presentation time s)``.

        Raises
        ------
        SourceError
            When the file can no longer be opened, ``start_frame`` lies
            beyond its end, or the decoder crashed (the frames before were
            yielded).

        """
        if self._pending is not None:
            process, first = self._pending
            self._pending = None
        else:
            process, first = self._start(), None
        self.decoder_pid = process.pid
        if self.loop:
            # The next pass's child starts now and waits ready: no start-up between passes.
            start_ahead(self.decoder)
        try:
            if first is None:
                process.wait_open()
                first = process.read()
                if first is None and not process.end_message:
                    raise SourceError(f'video file {self.path}: start_frame '
                                      f'{self.start_frame} is beyond its last frame '
                                      f'({process.next_index - 1})')
            item = first
            last_time = -math.inf
            while item is not None and not self.stopped:
                image, index, pts = item
                if self.end_frame != -1 and index >= self.end_frame:
                    return
                if image is None:
                    self._drop_reason = process.last_drop
                    yield None, index, last_time
                else:
                    # Presentation time when valid, else the nominal t = index / fps.
                    pts = pts if pts is not None and math.isfinite(pts) and pts >= 0 else -1.0
                    stamp = pts if pts > last_time else index / self.fps
                    if stamp <= last_time:
                        stamp = last_time + 1.0 / self.fps
                    last_time = stamp
                    yield image, index, stamp
                item = process.read()
            if process.end_message:
                self.last_error = process.end_message
        finally:
            process.close()

    def frames(self) -> Iterator[Frame]:
        """
        Yield the frames, looping when asked.

        Returns
        -------
        Iterator[Frame]
            ``Frame(image, stamp, index)``; ``index`` is the file's frame
            index on the first pass and keeps counting on later passes.

        """
        offset, count = 0.0, 0
        while not self.stopped:
            first = last = None
            for image, _, stamp in self._one_pass():
                if image is not None:
                    first = stamp if first is None else first
                    last = stamp
                if image is None:
                    # The decoder could not decode it, or it was too large.
                    self.dropped += 1
                    self.last_error = self._drop_reason or \
                        f'source {self.name}: empty or unreadable frame'
                elif self._accept(image):
                    self.frames_read += 1
                    yield Frame(image=image, stamp=offset + stamp,
                                index=self.start_frame + count)
                count += 1
            if not self.loop or first is None:
                return
            # The next pass starts one frame period after this one ended.
            offset += (last - first) + 1.0 / self.fps


def _natural_key(path: str) -> list:
    """
    Sort key that orders ``img2.png`` before ``img10.png``.

    Parameters
    ----------
    path : str
        A file name.

    Returns
    -------
    list
        Alternating text and integer parts.

    """
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', path)]


class ImageSequenceSource(FrameSource):
    """
    Frames from the images of a directory or a glob pattern.

    Parameters
    ----------
    spec : str or pathlib.Path
        A directory (its image files) or a glob such as ``'frames/*.png'``.
    fps : float, optional
        Frame rate giving the stamps ``index / fps``.
    loop, start_frame, end_frame, max_pixels
        As for :class:`VideoFileSource`.

    Raises
    ------
    SourceError
        No images match, bad fps or frame range.

    """

    def __init__(self, spec: str | Path, *, fps: float = DEFAULT_FPS, loop: bool = False,
                 start_frame: int = 0, end_frame: int = -1,
                 max_pixels: int = DEFAULT_MAX_PIXELS) -> None:
        super().__init__(str(spec), max_pixels=max_pixels)
        _check_range(self.name, start_frame, end_frame)
        if not (math.isfinite(fps) and fps > 0):
            raise SourceError(f'image source {spec}: fps must be positive, got {fps}')
        if Path(spec).is_dir():
            files = [str(p) for p in Path(spec).iterdir()
                     if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()]
        else:
            files = [f for f in glob.glob(str(spec)) if Path(f).is_file()]
        self.files = sorted(files, key=_natural_key)
        if not self.files:
            raise SourceError(f'image source {spec}: no image files found')
        stop = len(self.files) if end_frame == -1 else min(end_frame, len(self.files))
        if start_frame >= len(self.files):
            raise SourceError(f'image source {spec}: start_frame {start_frame} is beyond its '
                              f'{len(self.files)} images')
        self.fps = float(fps)
        self.loop = loop
        self.start_frame = start_frame
        self._stop_index = stop

    def frames(self) -> Iterator[Frame]:
        """
        Yield the images in natural order; unreadable files are counted and skipped.

        Returns
        -------
        Iterator[Frame]
            ``Frame(image, index / fps, index)``; indices keep counting
            across loops.

        """
        index = self.start_frame
        while not self.stopped:
            for path in self.files[self.start_frame:self._stop_index]:
                if self.stopped:
                    return
                image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
                if image is not None and image.ndim == 3 and image.shape[2] == 4:
                    image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
                if self._accept(image):
                    self.frames_read += 1
                    yield Frame(image=image, stamp=index / self.fps, index=index)
                else:
                    self.last_error = f'image source {self.name}: cannot read {path}'
                index += 1
            if not self.loop:
                return


CaptureFactory = Callable[[Any, int, list[int]], Any]


def _opencv_capture(target: Any, api: int, params: list[int]) -> Any:
    """
    Open an OpenCV capture (the default factory of :class:`LiveSource`).

    Parameters
    ----------
    target : int or str
        Device index or URL.
    api : int
        OpenCV backend (``cv2.CAP_V4L2``, ``cv2.CAP_FFMPEG``).
    params : list of int
        ``[property, value, ...]`` open parameters (timeouts).

    Returns
    -------
    cv2.VideoCapture
        The capture, opened or not.

    """
    return cv2.VideoCapture(target, api, params)


class ContainedCapture:
    """
    A stream read by a :class:`DecoderProcess`, with the OpenCV capture methods.

    :class:`LiveSource` drives it like a ``cv2.VideoCapture``; a decoder
    crash reads as a failed read (the source reconnects with its backoff)
    and :attr:`error` says what happened.

    Parameters
    ----------
    url : str
        The stream.
    decoder : str
        One of :data:`~vspeed_ros.core.intake.decoder.BACKENDS`.
    open_timeout_s, read_timeout_s : float
        Stream timeouts.
    rtsp_transport : str
        One of :data:`~vspeed_ros.core.intake.decoder.RTSP_TRANSPORTS`.
    max_pixels : int
        Larger frames come back as drops.

    """

    def __init__(self, url: str, *, decoder: str, open_timeout_s: float,
                 read_timeout_s: float, rtsp_transport: str, max_pixels: int) -> None:
        self.error = ''
        self._msec = 0.0
        self._process = DecoderProcess(url, backend=decoder, live=True,
                                       open_timeout_s=open_timeout_s,
                                       read_timeout_s=read_timeout_s,
                                       rtsp_transport=rtsp_transport, max_pixels=max_pixels)
        try:
            self._process.wait_open()
            self._opened = True
        except DecoderError as err:
            self.error = str(err)
            self._opened = False
            # The next attempt's child starts during the backoff.
            start_ahead(decoder)
        self._decoder = decoder

    @property
    def pid(self) -> int:
        """
        Return the process id of the decoder child.

        Returns
        -------
        int
            The child's pid.

        """
        return self._process.pid

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        """
        Tell whether the stream opened.

        Returns
        -------
        bool
            True when the decoder opened the stream.

        """
        return self._opened

    def read(self) -> tuple[bool, np.ndarray | None]:
        """
        Return the next frame.

        Returns
        -------
        tuple
            ``(True, image)``; ``(True, None)`` for a frame that could not be
            decoded (counted as dropped); ``(False, None)`` when the stream
            ended, failed or its decoder crashed (:attr:`error` says which).

        """
        try:
            item = self._process.read()
        except DecoderError as err:
            self.error = str(err)
            item = None
        else:
            if item is None:
                self.error = self._process.end_message
        if item is None:
            # The source reconnects after its backoff: its next child starts now.
            start_ahead(self._decoder)
            return False, None
        image, _, time_s = item
        # A drop has no time: -1 keeps LiveSource from taking it for a repeat.
        self._msec = -1.0 if image is None or time_s is None else time_s * 1000.0
        return True, image

    def get(self, prop: int) -> float:
        """
        Return the stream time of the last frame (``CAP_PROP_POS_MSEC``), else 0.

        Parameters
        ----------
        prop : int
            OpenCV property id.

        Returns
        -------
        float
            Milliseconds for ``cv2.CAP_PROP_POS_MSEC``, 0 otherwise.

        """
        return self._msec if prop == cv2.CAP_PROP_POS_MSEC else 0.0

    def release(self) -> None:
        """Stop the decoder child."""
        self._process.close()


class LiveSource(FrameSource):
    """
    A device or a stream: capture-time stamps, reconnects with backoff.

    Parameters
    ----------
    target : int or str
        Device index, device path or URL.
    api : int
        OpenCV backend.
    open_timeout_s, read_timeout_s : float, optional
        Timeouts passed to the backend (honoured by FFmpeg streams).
    backoff_initial_s, backoff_max_s : float, optional
        The k-th consecutive reconnect attempt waits
        ``min(backoff_initial_s * 2**k, backoff_max_s)``.
    max_attempts : int, optional
        Consecutive failed opens before giving up with :class:`SourceError`;
        -1 retries for ever.
    max_pixels : int, optional
        Larger frames are dropped and counted.
    capture_factory : callable, optional
        ``(target, api, params) -> capture`` (tests pass fakes).
    clock : callable, optional
        Returns the capture time in seconds (default ``time.time``).

    """

    live = True

    def __init__(self, target: Any, *, api: int, open_timeout_s: float = 5.0,
                 read_timeout_s: float = 5.0, backoff_initial_s: float = 0.5,
                 backoff_max_s: float = 30.0, max_attempts: int = -1,
                 max_pixels: int = DEFAULT_MAX_PIXELS,
                 capture_factory: CaptureFactory | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        super().__init__(str(target), max_pixels=max_pixels)
        for label, value in (('open_timeout_s', open_timeout_s),
                             ('read_timeout_s', read_timeout_s),
                             ('backoff_initial_s', backoff_initial_s),
                             ('backoff_max_s', backoff_max_s)):
            if not (math.isfinite(value) and value > 0):
                raise SourceError(f'source {target}: {label} must be positive, got {value}')
        self.target = target
        self.api = api
        self.open_timeout_s = open_timeout_s
        self.read_timeout_s = read_timeout_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.max_attempts = max_attempts
        self.connected = False
        #: The open capture while connected (None while down).
        self.capture: Any = None
        self._factory = capture_factory or _opencv_capture
        self._clock = clock

    def backoff_delay(self, attempt: int) -> float:
        """
        Return the wait before reconnect attempt ``attempt`` (0-based).

        Parameters
        ----------
        attempt : int
            Consecutive failed attempts so far.

        Returns
        -------
        float
            ``min(backoff_initial_s * 2**attempt, backoff_max_s)`` seconds.

        """
        return min(self.backoff_initial_s * 2.0 ** min(attempt, 60), self.backoff_max_s)

    def _open(self) -> Any:
        """
        Open the capture, retrying with backoff until it opens or we stop.

        Returns
        -------
        capture or None
            An opened capture, or None when stopped.

        Raises
        ------
        SourceError
            After ``max_attempts`` consecutive failures.

        """
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(self.open_timeout_s * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(self.read_timeout_s * 1000)]
        attempt = 0
        while not self.stopped:
            capture = self._factory(self.target, self.api, params)
            if capture is not None and capture.isOpened():
                return capture
            detail = getattr(capture, 'error', '')
            if capture is not None:
                capture.release()
            self.last_error = (f'source {self.name}: cannot open (attempt {attempt + 1})'
                               + (f': {detail}' if detail else ''))
            attempt += 1
            if 0 <= self.max_attempts <= attempt:
                raise SourceError(f'source {self.name}: cannot open after {attempt} attempt(s)'
                                  + (f' ({detail})' if detail else ''))
            self.wait(self.backoff_delay(attempt - 1))
        return None

    def frames(self) -> Iterator[Frame]:
        """
        Yield frames as they are captured; reconnect when the source goes down.

        Returns
        -------
        Iterator[Frame]
            ``Frame(image, capture time, index)``, stamps strictly
            increasing; a frame whose stream time repeats the previous one
            is not yielded again.

        Raises
        ------
        SourceError
            When the source cannot be (re)opened within ``max_attempts``.

        """
        index, last_stamp, ever_opened = 0, -math.inf, False
        while not self.stopped:
            capture = self._open()
            if capture is None:
                return
            if ever_opened:
                self.reconnects += 1
            ever_opened, self.connected = True, True
            self.capture = capture
            last_pts = None
            try:
                while not self.stopped:
                    ok, image = capture.read()
                    if not ok:
                        detail = getattr(capture, 'error', '')
                        self.last_error = (f'source {self.name}: read failed, reconnecting'
                                           + (f' ({detail})' if detail else ''))
                        break
                    msec = capture.get(cv2.CAP_PROP_POS_MSEC)
                    if last_pts is not None and msec > 0 and msec == last_pts:
                        continue  # the backend handed back the previous frame
                    last_pts = msec
                    if not self._accept(image):
                        continue
                    # Capture time, kept strictly increasing.
                    stamp = max(self._clock(), last_stamp + 1e-6)
                    last_stamp = stamp
                    self.frames_read += 1
                    yield Frame(image=image, stamp=stamp, index=index)
                    index += 1
            finally:
                self.connected = False
                self.capture = None
                capture.release()
            if not self.stopped:
                self.wait(self.backoff_delay(0))


class DeviceSource(LiveSource):
    """
    A V4L2 camera: ``0``, ``'2'`` or ``'/dev/video2'``.

    Parameters
    ----------
    device : int or str
        Device index or ``/dev/videoN`` path.
    **kwargs
        As for :class:`LiveSource` (``api`` is V4L2).

    """

    def __init__(self, device: int | str, **kwargs: Any) -> None:
        target: int | str = int(device) if str(device).isdigit() else str(device)
        super().__init__(target, api=cv2.CAP_V4L2, **kwargs)


class StreamSource(LiveSource):
    """
    An RTSP/HTTP/... stream, decoded in a child process with open and read timeouts.

    Parameters
    ----------
    url : str
        Stream URL; the scheme must be one of :data:`STREAM_SCHEMES`.
    decoder : str, optional
        ``'pyav'`` (default) or ``'opencv'``; both in a child process
        (:class:`ContainedCapture`), so a decoder crash is a reconnect.
    rtsp_transport : str, optional
        ``'tcp'`` (default), ``'udp'`` or ``'auto'`` (PyAV, ``rtsp://``).
    **kwargs
        As for :class:`LiveSource` (``api`` is FFmpeg); a ``capture_factory``
        replaces the child process (tests).

    Raises
    ------
    SourceError
        Unsupported scheme, decoder or transport.

    """

    def __init__(self, url: str, *, decoder: str = 'pyav', rtsp_transport: str = 'tcp',
                 **kwargs: Any) -> None:
        scheme = url.split('://', 1)[0].lower()
        if scheme not in STREAM_SCHEMES:
            raise SourceError(f'stream {url}: unsupported scheme {scheme!r} '
                              f'(supported: {", ".join(STREAM_SCHEMES)})')
        if decoder not in BACKENDS:
            raise SourceError(f'stream {url}: decoder must be one of {", ".join(BACKENDS)}, '
                              f'got {decoder!r}')
        if rtsp_transport not in RTSP_TRANSPORTS:
            raise SourceError(f'stream {url}: rtsp_transport must be one of '
                              f'{", ".join(RTSP_TRANSPORTS)}, got {rtsp_transport!r}')
        super().__init__(url, api=cv2.CAP_FFMPEG, **kwargs)
        self.decoder = decoder
        self.rtsp_transport = rtsp_transport
        if kwargs.get('capture_factory') is None:
            self._factory = self._contained

    def _contained(self, target: Any, api: int, params: list[int]) -> ContainedCapture:
        """Open the stream in a decoder child (the default factory)."""
        return ContainedCapture(str(target), decoder=self.decoder,
                                open_timeout_s=self.open_timeout_s,
                                read_timeout_s=self.read_timeout_s,
                                rtsp_transport=self.rtsp_transport, max_pixels=self.max_pixels)


def open_source(spec: str, *, loop: bool = False, start_frame: int = 0, end_frame: int = -1,
                fps: float = 0.0, open_timeout_s: float = 5.0, read_timeout_s: float = 5.0,
                max_pixels: int = DEFAULT_MAX_PIXELS, decoder: str = 'pyav',
                rtsp_transport: str = 'tcp') -> FrameSource:
    """
    Open a source from its description.

    Parameters
    ----------
    spec : str
        A video file; a directory of images or a glob; a device index or
        ``/dev/videoN``; an ``rtsp://`` / ``http://`` ... URL.
    loop, start_frame, end_frame : optional
        For files and images (see :class:`VideoFileSource`).
    fps : float, optional
        Frame rate for images (default :data:`DEFAULT_FPS`) or to override a
        video header (0 = the header's).
    open_timeout_s, read_timeout_s : float, optional
        For live sources.
    max_pixels : int, optional
        Larger frames are dropped and counted.
    decoder : str, optional
        Decoder of video files and streams: ``'pyav'`` or ``'opencv'``
        (both in a child process; devices and images use OpenCV in-process).
    rtsp_transport : str, optional
        For ``rtsp://`` streams read with PyAV: ``'tcp'``, ``'udp'``, ``'auto'``.

    Returns
    -------
    FrameSource
        The matching source.

    Raises
    ------
    SourceError
        Empty description, a path that does not exist, or a source that
        cannot be opened.

    """
    spec = str(spec).strip()
    if not spec:
        raise SourceError('source is empty: give a file, directory, device or URL')
    if '://' in spec:
        return StreamSource(spec, open_timeout_s=open_timeout_s,
                            read_timeout_s=read_timeout_s, max_pixels=max_pixels,
                            decoder=decoder, rtsp_transport=rtsp_transport)
    if spec.isdigit() or re.fullmatch(r'/dev/video\d+', spec):
        return DeviceSource(spec, open_timeout_s=open_timeout_s,
                            read_timeout_s=read_timeout_s, max_pixels=max_pixels)
    path = Path(spec)
    image_fps = fps if fps > 0 else DEFAULT_FPS
    if path.is_dir() or any(ch in spec for ch in '*?['):
        return ImageSequenceSource(spec, fps=image_fps, loop=loop, start_frame=start_frame,
                                   end_frame=end_frame, max_pixels=max_pixels)
    if not path.exists():
        raise SourceError(f'source {spec}: no such file or directory')
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSequenceSource(spec, fps=image_fps, loop=loop, start_frame=start_frame,
                                   end_frame=end_frame, max_pixels=max_pixels)
    return VideoFileSource(spec, loop=loop, start_frame=start_frame, end_frame=end_frame,
                           fps=fps, max_pixels=max_pixels, decoder=decoder)


def prepare_image(image: np.ndarray, *, width: int = 0, height: int = 0,
                  grayscale: bool = False) -> np.ndarray:
    """
    Resize and/or convert an image to gray, as intake's options ask.

    Parameters
    ----------
    image : numpy.ndarray
        ``(H, W)`` mono or ``(H, W, 3)`` BGR uint8 image.
    width, height : int, optional
        Target size; 0 keeps that side, or follows the other side's scale
        when only one is given (aspect ratio kept).
    grayscale : bool, optional
        Convert BGR to mono (``cv2.COLOR_BGR2GRAY``).

    Returns
    -------
    numpy.ndarray
        The prepared image (the input itself when nothing is asked).

    Raises
    ------
    ValueError
        Negative sizes.

    """
    if width < 0 or height < 0:
        raise ValueError(f'resize size must be >= 0, got {width}x{height}')
    if grayscale and image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    rows, cols = image.shape[:2]
    if width or height:
        # One side given: scale the other by the same factor.
        new_w = width or max(1, round(cols * height / rows))
        new_h = height or max(1, round(rows * width / cols))
        if (new_w, new_h) != (cols, rows):
            shrinking = new_w * new_h < cols * rows
            image = cv2.resize(image, (new_w, new_h),
                               interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    return image
