"""
Video decoding in a child process, frames handed over in shared memory.

A demuxer or decoder that writes out of bounds on a bad file (OpenCV's
bundled FFmpeg corrupts the heap on a 48x48 uncompressed AVI and the
process dies with ``malloc_consolidate(): invalid chunk size``) must not
take the process that reads the frames with it. :class:`DecoderProcess`
therefore runs the decoder in a child Python process
(:mod:`vspeed_ros.core.intake.decoder_child`, which imports PyAV or OpenCV and
never rclpy; numpy only for OpenCV) that inherits the environment as it is
(``LD_LIBRARY_PATH`` included). The two talk over a socket pair
(:class:`multiprocessing.connection.Connection`, small pickled messages)
and the pixels travel through a ring of ``slots`` frame buffers in one
:class:`multiprocessing.shared_memory.SharedMemory` block that the parent
creates, owns and unlinks (and the index of the frame the child is
decoding in a block of 8 bytes of its own):

- child -> parent, each message a list of items: ``('open', info)`` or
  ``('error', message)`` first; then ``('frame', generation, slot, shape,
  index, time)`` (``shape`` that of the slot's array: ``(height, width,
  3)`` BGR), ``('drop', index, message)``, ``('ring', nbytes)`` (a
  frame does not fit the slots: make a bigger ring) and finally ``('end',
  message)``;
- parent -> child: the configuration, ``('ring', generation, name,
  slot_bytes, slots)``, ``('free', generation, [slot, ...])`` once frames are
  copied out, and ``('stop',)``.

A file's frames are announced ``batch`` at a time (half the ring) and their
slots given back as many at a time, so each process wakes the other once
per batch rather than once per frame; a live source announces each frame at
once. Either side sends what it holds back before it blocks. The child
blocks when every slot holds a frame the parent has not read, so at most
``slots`` decoded frames wait. When the child dies (a signal, an exit), the
parent reads end-of-file on the socket and raises :class:`DecoderCrash`
naming the source, the frame being decoded and the signal.

Backends: ``'pyav'`` (PyAV, FFmpeg's Python binding; presentation times
from the stream's time base, RTSP transport and open/read timeouts) and
``'opencv'`` (``cv2.VideoCapture``, the fallback; ``CAP_PROP_POS_MSEC``).
"""

import atexit
from collections import deque
import math
import mmap
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
import os
from pathlib import Path
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
from typing import Any
import weakref

import numpy as np

from vspeed_ros.core.intake.decoder_child import journal_bytes, JOURNAL_HEADER, JOURNAL_RECORD

#: Decoders a file or stream can be read with.
BACKENDS = ('pyav', 'opencv')
#: RTSP transports (``'auto'``: FFmpeg's default, UDP then TCP).
RTSP_TRANSPORTS = ('tcp', 'udp', 'auto')
#: Most bytes the slots of one ring take together (fewer, never under 2, for big frames).
RING_BYTES = 64 * 1024 * 1024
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


class _ChildStart:
    """
    A decoder child just started: its process, socket and stderr file.

    The child imports its backend at once and then waits for its
    configuration, so one started ahead of time (:func:`start_ahead`) is
    ready when a :class:`DecoderProcess` takes it.

    Parameters
    ----------
    backend : str
        One of :data:`BACKENDS` (the module the child imports first).

    """

    def __init__(self, backend: str) -> None:
        parent_sock, child_sock = socket.socketpair()
        #: The environment it was started in (a spare started in another is not taken).
        self.environ = dict(os.environ)
        env = dict(self.environ)
        # The child runs without the site module (-S: the .pth files' imports, the
        # ROS wheels' bootstrap included, took 20 ms of every start) and finds this
        # package, PyAV and OpenCV where the parent found them: on its import path.
        package_root = str(Path(__file__).resolve().parents[3])
        path = [package_root] + [os.path.abspath(entry) for entry in sys.path if entry]
        env['PYTHONPATH'] = os.pathsep.join(dict.fromkeys(path))
        # FFmpeg's messages are the frames' drop reasons already (PyAV keeps
        # FFmpeg quiet; OpenCV is told to). What the child still prints, glibc's
        # last words included (to stderr, not the terminal), goes to a file read
        # for the crash message.
        env.setdefault('OPENCV_FFMPEG_LOGLEVEL', '-8')
        env['LIBC_FATAL_STDERR_'] = '1'
        self.stderr = tempfile.TemporaryFile()
        fd = child_sock.fileno()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, '-S', '-m', 'vspeed_ros.core.intake.decoder_child', str(fd),
                 backend],
                pass_fds=(fd,), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=self.stderr)
        except BaseException:
            parent_sock.close()
            self.stderr.close()
            raise
        finally:
            child_sock.close()
        self.conn = Connection(parent_sock.detach())

    def discard(self) -> None:
        """Stop the child (it ends at the closed socket) and reap it."""
        self.conn.close()
        try:
            self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr.close()


#: Children started ahead of time, one per backend at most (see start_ahead).
_spares: dict[str, _ChildStart] = {}
_spares_lock = threading.Lock()


def start_ahead(backend: str = 'pyav') -> None:
    """
    Start a decoder child now, for the next :class:`DecoderProcess` to take.

    Starting a child costs about 0.2 s of wall time (a Python and PyAV's
    import, ``bench/decode.py``); started while the caller does other work
    (``estimate`` building its pipeline, a looping file's current pass, a
    stream's backoff before it reconnects), that time is off the path to
    the first frame. At most one spare per backend is kept; it exits when
    this process does (its socket closes). Calling this again while a spare
    waits does nothing.

    Parameters
    ----------
    backend : str, optional
        One of :data:`BACKENDS`.

    Raises
    ------
    DecoderError
        An unknown backend.

    """
    if backend not in BACKENDS:
        raise DecoderError(f'decoder must be one of {", ".join(BACKENDS)}, got {backend!r}')
    with _spares_lock:
        spare = _spares.get(backend)
        if spare is not None and spare.proc.poll() is None:
            return
        if spare is not None:
            spare.discard()
        _spares[backend] = _ChildStart(backend)


def spare_pid(backend: str = 'pyav') -> int | None:
    """
    Return the process id of the spare decoder child of ``backend``.

    Parameters
    ----------
    backend : str, optional
        One of :data:`BACKENDS`.

    Returns
    -------
    int or None
        Its pid, or None when none waits.

    """
    with _spares_lock:
        spare = _spares.get(backend)
        return None if spare is None else spare.proc.pid


def drop_spares() -> None:
    """Stop every spare decoder child (also done at exit)."""
    with _spares_lock:
        spares = list(_spares.values())
        _spares.clear()
    for spare in spares:
        spare.discard()


def _take_spare(backend: str) -> _ChildStart | None:
    """
    Take the spare child of ``backend`` when it is alive and has this environment.

    Returns
    -------
    _ChildStart or None
        The spare, now the caller's; None when there is none to take (a
        dead one or one from another environment is discarded).

    """
    with _spares_lock:
        spare = _spares.pop(backend, None)
    if spare is None:
        return None
    if spare.proc.poll() is None and spare.environ == dict(os.environ):
        return spare
    spare.discard()
    return None


atexit.register(drop_spares)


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
        Frame buffers in the shared-memory ring (>= 1; fewer when they would
        take more than :data:`RING_BYTES`). Default: 8 for a file (decoding
        runs ahead of a consumer whose time per frame varies), 4 for a stream.
    threads : int, optional
        Decoder threads (PyAV): 1 (the default) decodes in the child's own
        thread, which already runs beside the reader's; 0 lets FFmpeg choose
        (frame and slice threads, one per core: at 640x480 H.264 0.15 to
        0.2 ms more CPU a frame and no faster on 2 shared cores, and frames
        of latency for a stream); more sets that many frame/slice threads.

    """

    def __init__(self, spec: str, *, backend: str = 'pyav', live: bool = False,
                 start_frame: int = 0, open_timeout_s: float = 5.0,
                 read_timeout_s: float = 5.0, rtsp_transport: str = 'tcp',
                 max_pixels: int = 50_000_000, slots: int = 0, threads: int = 1) -> None:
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
        #: The ring's name (to unlink it) and the parent's own mapping of it: frames
        #: lent out are views of the mapping, which lives as long as they do.
        self._ring: SharedMemory | None = None
        self._map: mmap.mmap | None = None
        self._ring_slots = 0
        #: Slots lent out as views (this generation), and those whose views died.
        self._lent = 0
        self._released: list[tuple[int, int]] = []
        self._generation = 0
        self._slot_bytes = 0
        self._ended = False
        self._slots = int(slots) if slots > 0 else (4 if live else 8)
        # Frames announced (and slots given back) per message: half the ring for a
        # file; one for a live source, whose every frame is due at once.
        self._batch = 1 if live else max(1, self._slots // 2)
        self._items: deque = deque()
        self._frees: list[int] = []
        # The index of the frame being decoded, in a block of its own that the child
        # maps before it decodes anything: a decoder that writes into memory it
        # freed (OpenCV's FFmpeg on the fault clip) can hit a ring mapped later at
        # that address, never this block.
        # It also journals the frames decoded but not yet announced (see
        # decoder_child.JOURNAL_HEADER), which a crash does not take with it.
        self._index: SharedMemory | None = SharedMemory(
            create=True, size=journal_bytes(self._batch))
        JOURNAL_HEADER.pack_into(self._index.buf, 0, -1, 0)
        #: The crash to raise once the frames recovered from the journal are read.
        self._crashed: DecoderCrash | None = None
        try:
            child = _take_spare(backend) or _ChildStart(backend)
        except BaseException:
            self._drop_index()
            raise
        self._proc, self._conn, self._stderr = child.proc, child.conn, child.stderr
        self._send(('config', {'spec': spec, 'backend': backend, 'live': live,
                               'start_frame': int(start_frame),
                               'open_timeout_s': float(open_timeout_s),
                               'read_timeout_s': float(read_timeout_s),
                               'rtsp_transport': rtsp_transport,
                               'max_pixels': int(max_pixels), 'batch': self._batch,
                               'index_name': self._index.name,
                               'threads': int(threads)}))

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
                            f'{self.decoding_index()}{last}')

    def decoding_index(self) -> int:
        """
        Return the index of the frame the child is (or was last) decoding.

        The child writes it into a shared block of 8 bytes before each
        frame, so it is right also for frames decoded but not yet announced.

        Returns
        -------
        int
            That index (at least :attr:`next_index`).

        """
        index = self.next_index
        if self._index is not None:
            index = max(index, struct.unpack_from('<q', self._index.buf, 0)[0])
        return index

    def journaled(self) -> int:
        """
        Return how many decoded frames (and drops) the child holds unannounced.

        They are in the journal block, from which :meth:`read` still returns
        them when the child dies before it sends them.

        Returns
        -------
        int
            The number of journaled items (0 once the block is gone).

        """
        if self._index is None:
            return 0
        return JOURNAL_HEADER.unpack_from(self._index.buf, 0)[1]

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

    def _receive(self) -> list:
        """
        Return the child's next message (a list of items), sending the freed slots first.

        Raises
        ------
        DecoderCrash
            The child died, or said nothing within the watchdog time (it is
            killed then).

        """
        if self._crashed is not None:
            crash, self._crashed = self._crashed, None
            raise crash
        self._flush_frees()
        try:
            if not self._conn.poll(self._watchdog_s):
                self._proc.kill()
                crash = self._crash()
                self._crashed = DecoderCrash(f'{crash}; it hung for {self._watchdog_s:.0f} s')
            else:
                return self._conn.recv()
        except (EOFError, OSError):
            self._crashed = self._crash()
        # The frames the child decoded before it died, then the crash.
        recovered = self._recover()
        if recovered:
            return recovered
        crash, self._crashed = self._crashed, None
        raise crash

    def _recover(self) -> list:
        """
        Return the journaled items of a dead child that were never announced.

        Returns
        -------
        list
            ``frame`` and ``drop`` items past :attr:`next_index` (and past
            the items already received), in their order.

        """
        if self._index is None or self._map is None:
            return []
        _, count = JOURNAL_HEADER.unpack_from(self._index.buf, 0)
        # Called with every received item read: those up to next_index - 1.
        last = self.next_index - 1
        items = []
        for k in range(min(max(count, 0), self._batch + 1)):
            kind, generation, slot, height, width, channels, index, timed, time_s = \
                JOURNAL_RECORD.unpack_from(self._index.buf,
                                           JOURNAL_HEADER.size + JOURNAL_RECORD.size * k)
            if index <= last:
                continue
            if kind == 1 and generation == self._generation and 0 <= slot < self._ring_slots \
                    and height * width * channels <= self._slot_bytes:
                items.append(('frame', generation, slot, (height, width, channels), index,
                              time_s if timed else None))
            elif kind == 2:
                items.append(('drop', index, f'source {self.spec}: frame {index} dropped '
                              '(its reason was lost when the decoder died)'))
            last = index
        return items

    def _collect(self) -> None:
        """Move the slots of lent frames that are garbage now to the slots to give back."""
        while self._released:
            generation, slot = self._released.pop()
            if generation == self._generation:
                self._lent -= 1
                self._frees.append(slot)

    def _flush_frees(self) -> None:
        """Give the slots copied out, and those of views that died, back to the child."""
        self._collect()
        if self._frees:
            self._send(('free', self._generation, self._frees))
            self._frees = []

    def _next_item(self) -> tuple:
        """Return the child's next item (a message holds one or a batch)."""
        if not self._items:
            self._items.extend(self._receive())
        return self._items.popleft()

    def _make_ring(self, nbytes: int) -> None:
        """
        Replace the ring with one whose slots hold ``nbytes`` each.

        At most :data:`RING_BYTES` of slots (never under 2), and fewer when
        the shared-memory file system has not room for them (a child writing
        past it would die of SIGBUS).

        Raises
        ------
        DecoderError
            Not even one frame fits.

        """
        self._drop_ring()
        self._frees = []
        self._lent = 0
        self._generation += 1
        self._slot_bytes = int(nbytes)
        slots = min(self._slots, max(2, RING_BYTES // max(1, nbytes)))
        try:
            stat = os.statvfs('/dev/shm')
            room = stat.f_bavail * stat.f_frsize
            slots = min(slots, int(room // max(1, nbytes)))
        except OSError:
            pass  # no /dev/shm to ask: take the slots asked for
        if slots < 1:
            self.close()
            raise DecoderError(f'source {self.spec}: no room in /dev/shm for one frame of '
                               f'{nbytes} bytes')
        self._ring = SharedMemory(create=True, size=self._slot_bytes * slots)
        self._ring_slots = slots
        # A mapping of our own, which no close() unmaps while a frame lent out
        # views it; the SharedMemory object is kept only to unlink the name.
        self._map = mmap.mmap(self._ring._fd, self._ring.size)
        self._ring.close()
        self._send(('ring', self._generation, self._ring.name, self._slot_bytes, slots))

    def _drop_ring(self) -> None:
        """
        Unlink the ring (the parent owns it) and forget its mapping.

        The memory stays mapped until the last frame lent out of it is
        garbage (a frame is a view of the mapping); the child detaches itself.

        """
        self._map = None
        if self._ring is not None:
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
        message = self._next_item()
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
            ``(image, index, time)``: the BGR uint8 frame (None for a frame
            that could not be decoded or is over ``max_pixels``; the reason is
            in :attr:`last_drop`), its index in the input, and its
            presentation time in seconds (None when unknown). None at the
            end of the input (:attr:`end_message` says why it ended).

            The image is the caller's: while fewer than half the slots are
            lent out, a view of its ring slot (no copy; the slot goes back
            to the child when the array and every view of it are garbage),
            else a copy, so a caller that keeps frames never stalls the
            child. A kept view keeps the ring's memory mapped.

        Raises
        ------
        DecoderCrash
            The child died (a signal, an exit) or hung.

        """
        if self._ended and self._crashed is None:
            return None
        while True:
            message = self._next_item()
            kind = message[0]
            if kind == 'frame':
                _, generation, slot, shape, index, time_s = message
                nbytes = math.prod(shape)
                start = slot * self._slot_bytes
                image = np.frombuffer(self._map, np.uint8, nbytes, start).reshape(shape)
                self._collect()
                if self._lent < self._ring_slots // 2:
                    self._lent += 1
                    weakref.finalize(image, self._released.append, (generation, slot))
                else:
                    image = image.copy()
                    self._frees.append(slot)
                if len(self._frees) >= self._batch:
                    self._flush_frees()
                self.next_index = index + 1
                return image, index, time_s
            if kind == 'drop':
                self.next_index = message[1] + 1
                self.last_drop = message[2]
                return None, message[1], None
            if kind == 'ring':
                self._flush_frees()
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
        self._drop_index()
        self._ended = True

    def _drop_index(self) -> None:
        """Unmap and unlink the decoding-index block."""
        if self._index is not None:
            self._index.close()
            try:
                self._index.unlink()
            except FileNotFoundError:
                pass
            self._index = None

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
