"""
The decoder child of :class:`vspeed_ros.core.intake.decoder.DecoderProcess`.

Run as ``python -m vspeed_ros.core.intake.decoder_child FD`` by
:class:`~vspeed_ros.core.intake.decoder.DecoderProcess` only. The child is a fresh
interpreter, so what this module imports is paid at every start: it imports
the standard library and PyAV (or OpenCV and numpy for the ``'opencv'``
backend, on demand), never numpy for PyAV and never rclpy. Frames go into
the parent's shared-memory ring as bytes (a PyAV plane is a buffer): BGR,
converted here by FFmpeg's swscale (see :func:`ring_planes`).

The protocol (see :mod:`vspeed_ros.core.intake.decoder`): every child -> parent
message is a list of items, so that a file's frames are announced
``batch`` at a time (one wake-up of the parent per batch, not per frame);
the parent gives slots back in batches too. Either side sends what it holds
back before it blocks, so neither waits for the other's unsent message.
A block of its own (:data:`JOURNAL`) holds the index of the frame being
decoded and the items queued for the next batch, so that when this process
dies between batches the parent names the right frame and still gets the
frames decoded before it.
"""

import _posixshmem
import importlib
import mmap
import os
import pickle
import select
import signal
import struct
import sys
from typing import Any, Iterator

#: Container formats that store no presentation times (frames in
#: presentation order at the header's rate): their decode times are used.
_DTS_FORMATS = frozenset({'avi'})
#: PyAV ``thread_type`` values by the ``threads`` setting (0: FFmpeg's choice).
_THREAD_TYPES = {0: 'AUTO', 1: 'NONE'}

#: The journal block: the index of the frame being decoded and the number of
#: queued items (``<qq``), then one record per queued frame or drop:
#: ``kind`` (1 frame, 2 drop), ring generation, slot, height, width,
#: channels, frame index, has-time, time (``<8qd``). The parent reads it
#: only after this process died.
JOURNAL_HEADER = struct.Struct('<qq')
JOURNAL_RECORD = struct.Struct('<8qd')


#: Threads of swscale's conversion to BGR (PyAV's ``reformat(threads=...)``).
SWSCALE_THREADS = 1


def journal_bytes(batch: int) -> int:
    """
    Return the size of the journal block for a batch size.

    Parameters
    ----------
    batch : int
        Items announced per message (the queue holds at most that many).

    Returns
    -------
    int
        Bytes: the header and ``batch + 1`` records.

    """
    return JOURNAL_HEADER.size + JOURNAL_RECORD.size * (max(1, int(batch)) + 1)


class Channel:
    """
    The child's end of the parent's :class:`multiprocessing.connection.Connection`.

    The same wire format (a 4-byte big-endian length, then the pickle; the
    length -1 and 8 bytes for messages over 2 GiB) over the socket's file
    descriptor, without importing :mod:`multiprocessing` (tens of ms of
    start-up that every decoder child would pay).

    Parameters
    ----------
    fd : int
        The child's end of the socket pair.

    """

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def send(self, message: Any) -> None:
        """Send a picklable message."""
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        size = len(data)
        header = struct.pack('!i', size) if size <= 0x7fffffff else \
            struct.pack('!iQ', -1, size)
        view = memoryview(header + data)
        while view:
            view = view[os.write(self.fd, view):]

    def _read(self, size: int) -> bytes:
        """Read exactly ``size`` bytes (EOFError when the parent is gone)."""
        chunks, left = [], size
        while left:
            chunk = os.read(self.fd, left)
            if not chunk:
                raise EOFError
            chunks.append(chunk)
            left -= len(chunk)
        return b''.join(chunks)

    def recv(self) -> Any:
        """Return the next message (blocks)."""
        size, = struct.unpack('!i', self._read(4))
        if size == -1:
            size, = struct.unpack('!Q', self._read(8))
        return pickle.loads(self._read(size))

    def poll(self, timeout: float = 0.0) -> bool:
        """Tell whether a message (or the end) waits to be read."""
        return bool(select.select([self.fd], [], [], timeout)[0])


class SharedRing:
    """
    The child's mapping of the parent's ring (a POSIX shared-memory block).

    What :class:`multiprocessing.shared_memory.SharedMemory` does for an
    existing block, without importing :mod:`multiprocessing` and without
    registering the block with a resource tracker (the parent owns it and
    unlinks it).

    Parameters
    ----------
    name : str
        The block's name (``SharedMemory.name``).

    """

    def __init__(self, name: str) -> None:
        fd = _posixshmem.shm_open('/' + name, os.O_RDWR, mode=0o600)
        try:
            self._map = mmap.mmap(fd, os.fstat(fd).st_size)
        finally:
            os.close(fd)
        #: The block's bytes.
        self.buf = memoryview(self._map)

    def close(self) -> None:
        """Unmap the block."""
        self.buf.release()
        self._map.close()


class ChildRefusal(Exception):
    """The input cannot be opened or read; the message names the source."""


class _Stop(Exception):
    """The parent asked the child to stop (or went away)."""


def _reason(err: BaseException) -> str:
    """Return a one-line reason from a decoder exception."""
    # FFmpeg errors carry FFmpeg's text without the errno and file name.
    text = (getattr(err, 'strerror', None) or str(err)).strip().splitlines()
    return text[0] if text else type(err).__name__


def _plane(plane: Any, row: int, rows: int) -> tuple[memoryview, int, int, int]:
    """Return a PyAV plane as ``(bytes, line size, row bytes, rows)``, without a copy."""
    # The view keeps the plane's frame (its owner) alive until it is copied.
    return memoryview(plane).cast('B'), plane.line_size, row, rows


def ring_planes(frame: Any) -> tuple[tuple[int, ...], list[tuple[memoryview, int, int, int]]]:
    """
    Return a PyAV frame as the BGR plane to copy into a ring slot, without a copy.

    The frame is converted to BGR by FFmpeg's swscale, which honours its
    colorspace and range tags (``VideoFrame.to_ndarray`` would copy it once
    more). Sending yuv420p as I420 and converting it in the parent with
    OpenCV's ``COLOR_YUV2BGR_I420`` halves the bytes and was cheaper, but
    OpenCV's rounding reads every pixel 0 to 2 levels brighter than swscale
    (up to 9 at colour edges) and the real clips' scores moved with it
    (highway_oncoming: 92.2 -> 78.1 % of its boxes found): the pixels are
    swscale's.

    Parameters
    ----------
    frame : av.VideoFrame
        A decoded frame.

    Returns
    -------
    tuple
        ``(shape, planes)``: the shape of the slot's array, ``(height, width,
        3)``, and the one plane as ``(bytes, line_size, row_bytes, rows)``: its
        rows are ``line_size`` bytes apart in ``bytes`` (negative for a
        bottom-up picture: the buffer holds the last row first), ``row_bytes``
        of each go into the slot.

    """
    # One swscale thread: PyAV's default (0, one per core) took 0.23 ms of CPU a
    # 640x480 frame against 0.14 ms for one, the same pixels (bench/decode.py's
    # table in docs/intake.md); the child already runs beside the reader.
    bgr = (frame if frame.format.name == 'bgr24'
           else frame.reformat(format='bgr24', threads=SWSCALE_THREADS))
    return (bgr.height, bgr.width, 3), [_plane(bgr.planes[0], 3 * bgr.width, bgr.height)]


def pyav_frames(config: dict[str, Any], info: dict[str, Any],
                decoding: 'ChildRing') -> Iterator[tuple]:
    """
    Open the input with PyAV; fill ``info``; yield its frames.

    Parameters
    ----------
    config : dict
        The parent's configuration.
    info : dict
        Filled with the header's fps, frame count, size, codec and format
        before the first item is yielded.
    decoding : ChildRing
        Told the index of each frame before it is decoded.

    Returns
    -------
    Iterator[tuple]
        ``('frame', index, time, (shape, planes))`` (see
        :func:`ring_planes`), ``('drop',
        index, message)`` or ``('end', message)``; the first item is
        ``('open',)``.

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
        raise ChildRefusal(f'source {spec}: cannot open it ({_reason(err)})') from None
    try:
        if not container.streams.video:
            raise ChildRefusal(f'source {spec}: has no video stream')
        stream = container.streams.video[0]
        threads = int(config.get('threads', 1))
        stream.thread_type = _THREAD_TYPES.get(threads, 'AUTO')
        if threads > 1:
            stream.codec_context.thread_count = threads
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
            decoding.mark(index)
            try:
                packet = next(packets)
            except StopIteration:
                return
            except av.FFmpegError as err:
                if config['live']:
                    raise ChildRefusal(f'source {spec}: read failed ({_reason(err)})') from None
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
                yield ('frame', index, time_s, ring_planes(frame))
                index += 1
    finally:
        container.close()


def opencv_frames(config: dict[str, Any], info: dict[str, Any],
                  decoding: 'ChildRing') -> Iterator[tuple]:
    """
    Open the input with ``cv2.VideoCapture``; fill ``info``; yield its frames.

    Parameters
    ----------
    config, info, decoding
        As for :func:`pyav_frames`.

    Returns
    -------
    Iterator[tuple]
        As :func:`pyav_frames`; times from ``CAP_PROP_POS_MSEC``.

    """
    import cv2
    import numpy as np

    spec = config['spec']
    if config['live']:
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(config['open_timeout_s'] * 1000),
                  cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(config['read_timeout_s'] * 1000)]
        capture = cv2.VideoCapture(spec, cv2.CAP_FFMPEG, params)
    else:
        capture = cv2.VideoCapture(spec)
    try:
        if not capture.isOpened():
            raise ChildRefusal(f'source {spec}: OpenCV cannot open it (not a video?)')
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
            decoding.mark(index)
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
                image = np.ascontiguousarray(image)
                time_s = msec / 1000.0 if np.isfinite(msec) and msec >= 0 else None
                row = image.shape[1] * 3
                yield ('frame', index, time_s,
                       (image.shape, [(memoryview(image).cast('B'), row, row, image.shape[0])]))
            index += 1
    finally:
        capture.release()


class ChildRing:
    """
    The child's side of the parent's ring: free slots, batched announcements.

    Parameters
    ----------
    conn : Channel
        The child's end of the socket pair.
    batch : int
        Frames announced per message (1: each at once, for live sources).
    index : SharedRing
        The parent's journal block (see :data:`JOURNAL_HEADER`).

    """

    def __init__(self, conn: Channel, batch: int, index: SharedRing) -> None:
        self.conn = conn
        self.index = index
        self.batch = max(1, int(batch))
        self.journaled = 0
        self.generation = 0
        self.slot_bytes = 0
        self.memory: SharedRing | None = None
        self.free: list[int] = []
        self.pending: list[tuple] = []
        self.announced = 0

    def handle(self, message: tuple) -> None:
        """Apply a parent message (``free``, ``ring``, ``stop``)."""
        if message[0] == 'stop':
            raise _Stop
        if message[0] == 'free':
            if message[1] == self.generation:
                self.free.extend(message[2])
        elif message[0] == 'ring':
            if self.memory is not None:
                self.memory.close()
            _, self.generation, name, self.slot_bytes, slots = message
            self.memory = SharedRing(name)
            self.free = list(range(slots))

    def receive(self) -> None:
        """Send what is pending, then block for one parent message and apply it."""
        self.flush()
        try:
            self.handle(self.conn.recv())
        except (EOFError, OSError):
            raise _Stop from None

    def send(self, item: tuple) -> None:
        """Queue an item (journaled); send the queue when it holds a batch of them."""
        self.pending.append(item)
        self.journal(item)
        # The first frame goes at once (the parent's probe waits for it).
        if len(self.pending) >= self.batch or self.announced == 0:
            self.flush()
            # Once a batch: slots given back, or a stop.
            self.poll()

    def flush(self) -> None:
        """Send the queued items as one message."""
        if self.pending:
            self.conn.send(self.pending)
            self.announced += len(self.pending)
            self.pending = []
            # Cleared after the send: dying in between, the parent has the items
            # twice and keeps those past the last one it read.
            self.journaled = 0
            struct.pack_into('<q', self.index.buf, 8, 0)

    def journal(self, item: tuple) -> None:
        """Write a queued frame or drop into the journal block, then count it."""
        if self.journaled > self.batch:
            return
        if item[0] == 'frame':
            _, generation, slot, shape, index, time_s = item
            record = (1, generation, slot, *shape, index, time_s is not None, time_s or 0.0)
        elif item[0] == 'drop':
            record = (2, 0, 0, 0, 0, 0, item[1], False, 0.0)
        else:
            return
        JOURNAL_RECORD.pack_into(self.index.buf, JOURNAL_HEADER.size
                                 + JOURNAL_RECORD.size * self.journaled, *record)
        self.journaled += 1
        struct.pack_into('<q', self.index.buf, 8, self.journaled)

    def mark(self, index: int) -> None:
        """Record the index of the frame about to be decoded (for a crash message)."""
        struct.pack_into('<q', self.index.buf, 0, index)

    def put(self, shape: tuple[int, ...], planes: list[tuple[memoryview, int, int, int]]) -> int:
        """
        Copy a frame into a free slot (a bigger ring first if needed).

        Parameters
        ----------
        shape : tuple of int
            The shape of the slot's array (its bytes: the product).
        planes : list of tuple
            Per plane ``(bytes, line_size, row_bytes, rows)``, copied one
            after the other: ``rows`` rows of ``row_bytes``, ``line_size``
            bytes apart in ``bytes`` (negative: ``bytes`` holds the rows
            bottom-up).

        Returns
        -------
        int
            The slot.

        """
        nbytes = 1
        for size in shape:
            nbytes *= size
        if self.memory is None or nbytes > self.slot_bytes:
            wanted = self.generation + 1
            self.pending.append(('ring', nbytes))
            while self.generation != wanted:
                self.receive()
        if not self.free:
            # Take the slots the parent gave back meanwhile, blocking only when none.
            self.poll()
            while not self.free:
                self.receive()
        slot = self.free.pop()
        start = slot * self.slot_bytes
        target = self.memory.buf
        for data, line_size, row, rows in planes:
            size = row * rows
            if line_size == row:
                target[start:start + size] = data[:size]
            else:
                # Padded rows, or a bottom-up picture (an uncompressed AVI: negative
                # line size, the buffer holding the last row first): row by row, top first.
                step = abs(line_size)
                for r in range(rows):
                    source = (rows - 1 - r) * step if line_size < 0 else r * step
                    target[start + r * row:start + (r + 1) * row] = data[source:source + row]
            start += size
        return slot

    def poll(self) -> None:
        """Apply the parent messages already waiting."""
        try:
            while self.conn.poll(0):
                self.handle(self.conn.recv())
        except (EOFError, OSError):
            raise _Stop from None

    def close(self) -> None:
        """Detach from the ring and the index block."""
        if self.memory is not None:
            self.memory.close()
            self.memory = None
        self.index.close()


def child_main(fd: int, backend: str = '') -> int:
    """
    Run the child: read the configuration, decode, hand the frames over.

    Parameters
    ----------
    fd : int
        The child's end of the socket pair.
    backend : str, optional
        The backend to import before the configuration comes (``'pyav'``
        or ``'opencv'``), so that a child started ahead of time waits ready.

    Returns
    -------
    int
        0 (also when the input cannot be opened: that is a message).

    """
    # Ctrl-C in a terminal reaches the whole process group: the parent stops
    # this child itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Every frame's converted copy is the same size: keep freed blocks for reuse
    # instead of faulting their pages in again (see vspeed_ros.core.intake.allocator).
    from vspeed_ros.core.intake.allocator import keep_freed_memory
    keep_freed_memory()
    if backend:
        # Most of a start's time (PyAV: 0.1 s, mostly the standard library it imports).
        importlib.import_module('av' if backend == 'pyav' else 'cv2')
    conn = Channel(fd)
    try:
        _, config = conn.recv()
    except (EOFError, OSError):
        return 0
    # Mapped before anything is decoded (see DecoderProcess).
    ring = ChildRing(conn, config.get('batch', 1), SharedRing(config['index_name']))
    info: dict[str, Any] = {}
    reader = pyav_frames if config['backend'] == 'pyav' else opencv_frames
    try:
        for item in reader(config, info, ring):
            if item[0] == 'open':
                conn.send([('open', info)])
            elif item[0] == 'frame':
                _, index, time_s, (shape, planes) = item
                slot = ring.put(shape, planes)
                ring.send(('frame', ring.generation, slot, shape, index, time_s))
            elif item[0] == 'drop':
                ring.send(item)
            elif item[0] == 'end':
                ring.pending.append(item)
                ring.flush()
                return 0
        ring.pending.append(('end', ''))
        ring.flush()
    except ChildRefusal as err:
        _send_quietly(ring, ('error', str(err)))
    except _Stop:
        pass
    except (BrokenPipeError, ConnectionResetError):
        pass
    finally:
        ring.close()
    return 0


def _send_quietly(ring: ChildRing, item: tuple) -> None:
    """Send what is pending and ``item``, ignoring a parent that is gone."""
    try:
        ring.pending.append(item)
        ring.flush()
    except OSError:
        pass


if __name__ == '__main__':
    status = child_main(int(sys.argv[1]), *sys.argv[2:3])
    # Everything is sent and the ring detached: skip the interpreter's teardown
    # (tens of ms with PyAV loaded, which the parent would wait for at close).
    sys.stderr.flush()
    os._exit(status)
