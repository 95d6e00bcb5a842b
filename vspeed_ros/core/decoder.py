"""
Video decoding in a child process, frames handed over in shared memory.

A demuxer or decoder that writes out of bounds on a bad file (OpenCV's
bundled FFmpeg corrupts the heap on a 48x48 uncompressed AVI and the
process dies with ``malloc_consolidate(): invalid chunk size``) must not
take the process that reads the frames with it. :class:`DecoderProcess`
therefore runs the decoder in a child Python process that imports only
this module (numpy, and PyAV or OpenCV; never rclpy) and inherits the
environment as it is (``LD_LIBRARY_PATH`` included). The two talk over a
socket pair (:class:`multiprocessing.connection.Connection`, small pickled
messages) and the pixels travel through a ring of ``slots`` frame buffers in
one :class:`multiprocessing.shared_memory.SharedMemory` block that the parent
creates, owns and unlinks:

- child -> parent: ``('open', info)`` or ``('error', message)`` first; then
  ``('frame', generation, slot, shape, index, time)``, ``('drop', index,
  message)``, ``('ring', nbytes)`` (a frame does not fit the slots: make a
  bigger ring) and finally ``('end', message)``;
- parent -> child: the configuration, ``('ring', generation, name,
  slot_bytes, slots)``, ``('free', generation, slot)`` once a frame is copied out,
  and ``('stop',)``.

The child blocks when every slot holds a frame the parent has not read, so
at most ``slots`` decoded frames wait. When the child dies (a signal, an
exit), the parent reads end-of-file on the socket and raises
:class:`DecoderCrash` naming the source, the frame being decoded and the
signal.

Backends: ``'pyav'`` (PyAV, FFmpeg's Python binding; presentation times
from the stream's time base, RTSP transport and open/read timeouts) and
``'opencv'`` (``cv2.VideoCapture``, the fallback; ``CAP_PROP_POS_MSEC``).
Run as ``python -m vspeed_ros.core.decoder FD`` by :class:`DecoderProcess`
only.
"""

from multiprocessing import resource_tracker
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import tempfile
from typing import Any, Iterator

import numpy as np

#: Decoders a file or stream can be read with.
BACKENDS = ('pyav', 'opencv')
#: RTSP transports (``'auto'``: FFmpeg's default, UDP then TCP).
RTSP_TRANSPORTS = ('tcp', 'udp', 'auto')
#: Container formats that store no presentation times (frames in
#: presentation order at the header's rate): their decode times are used.
_DTS_FORMATS = frozenset({'avi'})
#: Seconds the parent waits for a file decoder before it calls it hung.
FILE_WATCHDOG_S = 60.0


class SourceError(ValueError):
    """A source that cannot be opened or read; the message names the source."""


class DecoderError(SourceError):
    """The decoder refused the input (cannot open, no video); names the source."""


class DecoderCrash(DecoderError):
    """The decoder process died (a signal or an exit); names source, frame and signal."""


def _describe_exit(returncode: int | None) -> str:
    """
    Say how a child process ended.

    Parameters
    ----------
    returncode : int or None
        :attr:`subprocess.Popen.returncode` (negative: killed by that signal).

    Returns
    -------
    str
        ``'killed by signal 6 (SIGABRT)'``, ``'exited with status 3'`` or
        ``'did not exit'``.

    """
    if returncode is None:
        return 'did not exit'
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = 'unknown'
        return f'killed by signal {-returncode} ({name})'
    return f'exited with status {returncode}'


class DecoderProcess:
    """
    One decoding pass over a file or one connection to a stream, in a child process.

    Parameters
    ----------
    spec : str
        File path or URL.
    backend : str, optional
        One of :data:`BACKENDS`.
    live : bool, optional
        A stream (``spec`` is a URL): the open and read timeouts apply.
    start_frame : int, optional
        Frames before this index are decoded and skipped in the child
        (not converted, not handed over).
    open_timeout_s, read_timeout_s : float, optional
        Stream timeouts (PyAV's ``timeout``, OpenCV's open/read timeouts).
    rtsp_transport : str, optional
        One of :data:`RTSP_TRANSPORTS` (PyAV, ``rtsp://`` only).
    max_pixels : int, optional
        Frames with more pixels are not converted; they come back as drops.
    slots : int, optional
        Frame buffers in the shared-memory ring (>= 1).

    """

    def __init__(self, spec: str, *, backend: str = 'pyav', live: bool = False,
                 start_frame: int = 0, open_timeout_s: float = 5.0,
                 read_timeout_s: float = 5.0, rtsp_transport: str = 'tcp',
                 max_pixels: int = 50_000_000, slots: int = 4) -> None:
        if backend not in BACKENDS:
            raise DecoderError(f'source {spec}: decoder must be one of {", ".join(BACKENDS)}, '
                               f'got {backend!r}')
        if rtsp_transport not in RTSP_TRANSPORTS:
            raise DecoderError(f'source {spec}: rtsp_transport must be one of '
                               f'{", ".join(RTSP_TRANSPORTS)}, got {rtsp_transport!r}')
        self.spec = spec
        self.backend = backend
        self.live = live
        self.info: dict[str, Any] = {}
        #: Index of the next frame the child decodes (for crash messages).
        self.next_index = start_frame
        self._watchdog_s = (open_timeout_s + read_timeout_s + 5.0) if live else FILE_WATCHDOG_S
        self._ring: SharedMemory | None = None
        self._generation = 0
        self._slot_bytes = 0
        self._ended = False
        parent_sock, child_sock = socket.socketpair()
        env = dict(os.environ)
        # The child finds this package where the parent found it.
        package_root = str(Path(__file__).resolve().parents[2])
        env['PYTHONPATH'] = os.pathsep.join(filter(None, [package_root,
                                                          env.get('PYTHONPATH', '')]))
        # FFmpeg's messages are the frames' drop reasons already (PyAV keeps
        # FFmpeg quiet; OpenCV is told to). What the child still prints, glibc's
        # last words included (to stderr, not the terminal), goes to a file read
        # for the crash message.
        env.setdefault('OPENCV_FFMPEG_LOGLEVEL', '-8')
        env['LIBC_FATAL_STDERR_'] = '1'
        self._stderr = tempfile.TemporaryFile()
        fd = child_sock.fileno()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, '-m', 'vspeed_ros.core.decoder', str(fd)],
                pass_fds=(fd,), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=self._stderr)
        finally:
            child_sock.close()
        self._conn = Connection(parent_sock.detach())
        self._send(('config', {'spec': spec, 'backend': backend, 'live': live,
                               'start_frame': int(start_frame),
                               'open_timeout_s': float(open_timeout_s),
                               'read_timeout_s': float(read_timeout_s),
                               'rtsp_transport': rtsp_transport,
                               'max_pixels': int(max_pixels), 'slots': int(max(1, slots))}))
        self._slots = int(max(1, slots))

    @property
    def pid(self) -> int:
        """
        Return the process id of the decoder child.

        Returns
        -------
        int
            The child's pid.

        """
        return self._proc.pid

    # -- messages ---------------------------------------------------------
    def _send(self, message: tuple) -> None:
        """Send a message to the child; a dead child shows at the next receive."""
        try:
            self._conn.send(message)
        except OSError:
            pass

    def _crash(self) -> DecoderCrash:
        """Return the error for a child that is gone (reaps it first)."""
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._ended = True
        how = _describe_exit(self._proc.returncode)
        said = self.child_stderr().strip().splitlines()
        last = f': {said[-1].strip()[:200]}' if said else ''
        return DecoderCrash(f'source {self.spec}: {self.backend} decoder {how} at frame '
                            f'{self.next_index}{last}')

    def child_stderr(self) -> str:
        """
        Return the end of what the child wrote on stderr (at most 4 kB).

        Returns
        -------
        str
            The text ('' when it wrote nothing).

        """
        try:
            size = self._stderr.seek(0, os.SEEK_END)
            self._stderr.seek(max(0, size - 4096))
            return self._stderr.read().decode('utf-8', 'replace')
        except (OSError, ValueError):
            return ''

    def _receive(self) -> tuple:
        """
        Return the child's next message.

        Raises
        ------
        DecoderCrash
            The child died, or said nothing within the watchdog time (it is
            killed then).

        """
        try:
            if not self._conn.poll(self._watchdog_s):
                self._proc.kill()
                crash = self._crash()
                raise DecoderCrash(f'{crash}; it hung for {self._watchdog_s:.0f} s')
            return self._conn.recv()
        except (EOFError, OSError):
            raise self._crash() from None

    def _make_ring(self, nbytes: int) -> None:
        """
        Replace the ring with one whose slots hold ``nbytes`` each.

        Fewer slots are made when the shared-memory file system has not room
        for all of them (a child writing past it would die of SIGBUS).

        Raises
        ------
        DecoderError
            Not even one frame fits.

        """
        self._drop_ring()
        self._generation += 1
        self._slot_bytes = int(nbytes)
        slots = self._slots
        try:
            stat = os.statvfs('/dev/shm')
            slots = min(slots, int(stat.f_bavail * stat.f_frsize // max(1, nbytes)))
        except OSError:
            pass  # no /dev/shm to ask: take the slots asked for
        if slots < 1:
            self.close()
            raise DecoderError(f'source {self.spec}: no room in /dev/shm for one frame of '
                               f'{nbytes} bytes')
        self._ring = SharedMemory(create=True, size=self._slot_bytes * slots)
        self._send(('ring', self._generation, self._ring.name, self._slot_bytes, slots))

    def _drop_ring(self) -> None:
        """Close and unlink the ring (the parent owns it)."""
        if self._ring is not None:
            self._ring.close()
            try:
                self._ring.unlink()
            except FileNotFoundError:
                pass
            self._ring = None

    # -- API --------------------------------------------------------------
    def wait_open(self) -> dict[str, Any]:
        """
        Wait until the child has opened the input.

        Returns
        -------
        dict
            ``fps`` (header rate, 0 when unknown), ``frame_count`` (0 when
            unknown), ``width``, ``height``, ``codec``, ``format``.

        Raises
        ------
        DecoderError
            The input cannot be opened (the message names it and says why).
        DecoderCrash
            The child died while opening.

        """
        message = self._receive()
        if message[0] == 'error':
            self.close()
            raise DecoderError(message[1])
        self.info = message[1]
        return self.info

    def read(self) -> tuple[np.ndarray | None, int, float | None] | None:
        """
        Return the next frame.

        Returns
        -------
        tuple or None
            ``(image, index, time)``: a BGR uint8 copy of the frame (None for
            a frame that could not be decoded or is over ``max_pixels``; the
            reason is in :attr:`last_drop`), its index in the input, and its
            presentation time in seconds (None when unknown). None at the
            end of the input (:attr:`end_message` says why it ended).

        Raises
        ------
        DecoderCrash
            The child died (a signal, an exit) or hung.

        """
        if self._ended:
            return None
        while True:
            message = self._receive()
            kind = message[0]
            if kind == 'frame':
                _, generation, slot, shape, index, time_s = message
                nbytes = int(np.prod(shape))
                start = slot * self._slot_bytes
                # Copy out at once and give the slot back: the child decodes the
                # next frames meanwhile.
                image = np.frombuffer(self._ring.buf, np.uint8, nbytes, start).reshape(
                    shape).copy()
                self._send(('free', generation, slot))
                self.next_index = index + 1
                return image, index, time_s
            if kind == 'drop':
                self.next_index = message[1] + 1
                self.last_drop = message[2]
                return None, message[1], None
            if kind == 'ring':
                self._make_ring(message[1])
                continue
            if kind == 'end':
                self.end_message = message[1]
                self._ended = True
                return None
            if kind == 'error':
                self._ended = True
                raise DecoderError(message[1])

    last_drop = ''
    end_message = ''

    def close(self) -> None:
        """Stop the child (killed when it does not exit within 2 s) and free the ring."""
        if self._proc.poll() is None:
            self._send(('stop',))
            try:
                self._proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._conn.close()
        self._stderr.close()
        self._drop_ring()
        self._ended = True

    def __enter__(self) -> 'DecoderProcess':
        """Return self (``with`` closes it)."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the process."""
        self.close()

    def __del__(self) -> None:
        """Close the process when it is forgotten."""
        try:
            if not self._conn.closed:
                self.close()
        except (AttributeError, OSError):
            pass


# -- child side ---------------------------------------------------------------
class _Stop(Exception):
    """The parent asked the child to stop (or went away)."""


def _pyav_frames(config: dict[str, Any], info: dict[str, Any]) -> Iterator[tuple]:
    """
    Open the input with PyAV; fill ``info``; yield its frames.

    Parameters
    ----------
    config : dict
        The parent's configuration.
    info : dict
        Filled with the header's fps, frame count, size, codec and format
        before the first item is yielded.

    Returns
    -------
    Iterator[tuple]
        ``('frame', index, time, image)`` or ``('drop', index, message)``;
        the first item is ``('open',)``.

    """
    import av

    spec = config['spec']
    options = {}
    if config['live'] and spec.lower().startswith('rtsp') and config['rtsp_transport'] != 'auto':
        options['rtsp_transport'] = config['rtsp_transport']
    timeout = (config['open_timeout_s'], config['read_timeout_s']) if config['live'] else None
    try:
        container = av.open(spec, options=options, timeout=timeout)
    except (av.FFmpegError, OSError, ValueError) as err:
        raise DecoderError(f'source {spec}: cannot open it ({_reason(err)})') from None
    try:
        if not container.streams.video:
            raise DecoderError(f'source {spec}: has no video stream')
        stream = container.streams.video[0]
        stream.thread_type = 'AUTO'
        codec = stream.codec_context
        width, height = int(codec.width or 0), int(codec.height or 0)
        # A header larger than max_pixels explains the decoder's refusals below.
        hint = (f'; its header claims {width}x{height} pixels, more than max_pixels='
                f'{config["max_pixels"]}' if width * height > config['max_pixels'] else '')
        rate = stream.average_rate or stream.guessed_rate
        info.update(fps=float(rate) if rate else 0.0, frame_count=int(stream.frames or 0),
                    width=width, height=height, codec=codec.name,
                    format=container.format.name)
        # Presentation times from the stream's time base: t = pts * time_base.
        # AVI stores none (frames in presentation order at the header rate; FFmpeg's
        # guessed pts of packed B-frames go backwards), so its decode times are used.
        use_dts = bool(set(container.format.name.split(',')) & _DTS_FORMATS)
        yield ('open',)
        index = 0
        packets = container.demux(stream)
        while True:
            try:
                packet = next(packets)
            except StopIteration:
                return
            except av.FFmpegError as err:
                if config['live']:
                    raise DecoderError(f'source {spec}: read failed ({_reason(err)})') from None
                yield ('end', f'source {spec}: read error after frame {index - 1} '
                              f'({_reason(err)})')
                return
            try:
                decoded = packet.decode()
            except av.FFmpegError as err:
                yield ('drop', index, f'source {spec}: frame {index} cannot be decoded '
                                      f'({_reason(err)}{hint})')
                index += 1
                continue
            for frame in decoded:
                if index < config['start_frame']:
                    index += 1
                    continue
                if frame.width * frame.height > config['max_pixels']:
                    yield ('drop', index, f'source {spec}: frame of {frame.width}x'
                                          f'{frame.height} pixels exceeds max_pixels='
                                          f'{config["max_pixels"]}')
                    index += 1
                    continue
                ticks = frame.dts if use_dts else frame.pts
                if ticks is None:
                    ticks = frame.pts if use_dts else frame.dts
                time_s = None if ticks is None else float(ticks * frame.time_base)
                yield ('frame', index, time_s, _bgr_view(frame))
                index += 1
    finally:
        container.close()


def _bgr_view(frame: Any) -> np.ndarray:
    """
    Return a PyAV frame converted to BGR, as a view of the converted frame's plane.

    ``VideoFrame.to_ndarray`` would copy the plane into a new array, which
    is then copied into the ring: the view saves that copy (the ring slot is
    the only copy this process makes).

    Parameters
    ----------
    frame : av.VideoFrame
        A decoded frame.

    Returns
    -------
    numpy.ndarray
        ``(height, width, 3)`` uint8, rows ``line_size`` bytes apart.

    """
    bgr = frame if frame.format.name == 'bgr24' else frame.reformat(format='bgr24')
    plane = bgr.planes[0]
    rows = np.frombuffer(plane, np.uint8).reshape(bgr.height, plane.line_size)
    return rows[:, :3 * bgr.width].reshape(bgr.height, bgr.width, 3)


def _reason(err: BaseException) -> str:
    """Return a one-line reason from a decoder exception."""
    # FFmpeg errors carry FFmpeg's text without the errno and file name.
    text = (getattr(err, 'strerror', None) or str(err)).strip().splitlines()
    return text[0] if text else type(err).__name__


def _opencv_frames(config: dict[str, Any], info: dict[str, Any]) -> Iterator[tuple]:
    """
    Open the input with ``cv2.VideoCapture``; fill ``info``; yield its frames.

    Parameters
    ----------
    config, info
        As for :func:`_pyav_frames`.

    Returns
    -------
    Iterator[tuple]
        As :func:`_pyav_frames`; times from ``CAP_PROP_POS_MSEC``.

    """
    import cv2

    spec = config['spec']
    if config['live']:
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(config['open_timeout_s'] * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(config['read_timeout_s'] * 1000)]
        capture = cv2.VideoCapture(spec, cv2.CAP_FFMPEG, params)
    else:
        capture = cv2.VideoCapture(spec)
    try:
        if not capture.isOpened():
            raise DecoderError(f'source {spec}: OpenCV cannot open it (not a video?)')
        width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = capture.get(cv2.CAP_PROP_FPS)
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        info.update(fps=float(fps) if np.isfinite(fps) and fps > 0 else 0.0,
                    frame_count=int(count) if np.isfinite(count) and count > 0 else 0,
                    width=width, height=height, codec='', format='')
        yield ('open',)
        index = 0
        while True:
            if not capture.grab():
                return
            if index < config['start_frame']:
                index += 1
                continue
            ok, image = capture.retrieve()
            msec = capture.get(cv2.CAP_PROP_POS_MSEC)
            if not ok or image is None or image.size == 0:
                yield ('drop', index, f'source {spec}: frame {index} cannot be decoded')
            elif image.shape[0] * image.shape[1] > config['max_pixels']:
                yield ('drop', index, f'source {spec}: frame of {image.shape[1]}x'
                                      f'{image.shape[0]} pixels exceeds max_pixels='
                                      f'{config["max_pixels"]}')
            else:
                if image.ndim == 2:
                    image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
                time_s = msec / 1000.0 if np.isfinite(msec) and msec >= 0 else None
                yield ('frame', index, time_s, image)
            index += 1
    finally:
        capture.release()


class _ChildRing:
    """The child's view of the parent's ring: which slots are free."""

    def __init__(self, conn: Connection, slots: int) -> None:
        self.conn = conn
        self.slots = slots
        self.generation = 0
        self.slot_bytes = 0
        self.memory: SharedMemory | None = None
        self.free: list[int] = []

    def handle(self, message: tuple) -> None:
        """Apply a parent message (``free``, ``ring``, ``stop``)."""
        if message[0] == 'stop':
            raise _Stop
        if message[0] == 'free' and message[1] == self.generation:
            self.free.append(message[2])
        elif message[0] == 'ring':
            if self.memory is not None:
                self.memory.close()
            _, self.generation, name, self.slot_bytes, self.slots = message
            self.memory = SharedMemory(name=name)
            # The parent owns the block: this process's resource tracker must not
            # unlink it when the child exits.
            resource_tracker.unregister(self.memory._name, 'shared_memory')
            self.free = list(range(self.slots))

    def receive(self) -> None:
        """Block for one parent message and apply it."""
        try:
            self.handle(self.conn.recv())
        except (EOFError, OSError):
            raise _Stop from None

    def poll(self) -> None:
        """Apply the parent messages already waiting."""
        try:
            while self.conn.poll(0):
                self.handle(self.conn.recv())
        except (EOFError, OSError):
            raise _Stop from None

    def put(self, image: np.ndarray) -> int:
        """Copy an image into a free slot (a bigger ring first if needed); return the slot."""
        if self.memory is None or image.nbytes > self.slot_bytes:
            wanted = self.generation + 1
            self.conn.send(('ring', image.nbytes))
            while self.generation != wanted:
                self.receive()
        while not self.free:
            self.receive()
        slot = self.free.pop()
        target = np.frombuffer(self.memory.buf, np.uint8, image.nbytes, slot * self.slot_bytes)
        np.copyto(target.reshape(image.shape), image)
        return slot

    def close(self) -> None:
        """Detach from the ring."""
        if self.memory is not None:
            self.memory.close()
            self.memory = None


def child_main(fd: int) -> int:
    """
    Run the child: read the configuration, decode, hand the frames over.

    Parameters
    ----------
    fd : int
        The child's end of the socket pair.

    Returns
    -------
    int
        0 (also when the input cannot be opened: that is a message).

    """
    # Ctrl-C in a terminal reaches the whole process group: the parent stops
    # this child itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Every frame's converted copy is the same size: keep freed blocks for reuse
    # instead of faulting their pages in again (see vspeed_ros.core.allocator).
    from vspeed_ros.core.allocator import keep_freed_memory
    keep_freed_memory()
    conn = Connection(fd)
    try:
        _, config = conn.recv()
    except (EOFError, OSError):
        return 0
    ring = _ChildRing(conn, config['slots'])
    info: dict[str, Any] = {}
    reader = _pyav_frames if config['backend'] == 'pyav' else _opencv_frames
    try:
        for item in reader(config, info):
            ring.poll()
            if item[0] == 'open':
                conn.send(('open', info))
            elif item[0] == 'frame':
                _, index, time_s, image = item
                slot = ring.put(image)
                conn.send(('frame', ring.generation, slot, image.shape, index, time_s))
            elif item[0] == 'drop':
                conn.send(item)
            elif item[0] == 'end':
                conn.send(item)
                return 0
        conn.send(('end', ''))
    except DecoderError as err:
        _send_quietly(conn, ('error', str(err)))
    except _Stop:
        pass
    except (BrokenPipeError, ConnectionResetError):
        pass
    finally:
        ring.close()
    return 0


def _send_quietly(conn: Connection, message: tuple) -> None:
    """Send, ignoring a parent that is gone."""
    try:
        conn.send(message)
    except OSError:
        pass


if __name__ == '__main__':
    sys.exit(child_main(int(sys.argv[1])))
