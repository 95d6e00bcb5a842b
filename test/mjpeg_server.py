"""
An HTTP MJPEG test server on 127.0.0.1 that streams, stalls, goes down and comes back.

``multipart/x-mixed-replace`` JPEG frames (what IP cameras serve and FFmpeg's
``mpjpeg`` demuxer reads) from :class:`http.server.ThreadingHTTPServer` in a
daemon thread. Each frame is a flat grey image whose level encodes its serial
number (:func:`frame_level`), so a client can tell a new frame from a repeated
one after JPEG compression. The test drives it with :meth:`MjpegServer.set_mode`:

* ``'serve'``: frames at ``fps`` of the current ``size``;
* ``'stall'``: connections stay open but nothing more is sent;
* ``'down'``: open streams are cut and new requests get ``503``.
"""

import http.server
import socket
import threading
import time

import cv2
import numpy as np

#: Multipart boundary of the stream.
BOUNDARY = 'vspeedframe'
#: Grey level step between consecutive frame serial numbers (JPEG-safe).
LEVEL_STEP = 8
#: Distinct levels before the serial numbers wrap around.
LEVELS = 256 // LEVEL_STEP


def frame_level(serial: int) -> int:
    """
    Return the grey level of frame ``serial``.

    Parameters
    ----------
    serial : int
        0-based serial number of the frame.

    Returns
    -------
    int
        ``LEVEL_STEP * (serial mod LEVELS) + LEVEL_STEP // 2``, in 0..255.

    """
    return LEVEL_STEP * (serial % LEVELS) + LEVEL_STEP // 2


def level_serial(image: np.ndarray) -> int:
    """
    Recover ``serial mod LEVELS`` from a decoded frame.

    Parameters
    ----------
    image : numpy.ndarray
        A received frame (mono or BGR uint8).

    Returns
    -------
    int
        The serial number modulo :data:`LEVELS`.

    """
    return int(np.median(image)) // LEVEL_STEP % LEVELS


class MjpegServer:
    """
    The controllable MJPEG stream; use as a context manager.

    Parameters
    ----------
    size : tuple of int
        ``(width, height)`` of the frames.
    fps : float
        Frames per second while serving.

    Attributes
    ----------
    url : str
        ``http://127.0.0.1:PORT/stream.mjpg``.
    sent : int
        Frames sent so far (the next serial number).
    requests : int
        Stream requests received (each connection attempt of a client).

    """

    def __init__(self, size: tuple[int, int] = (64, 48), fps: float = 20.0) -> None:
        self.size = size
        self.fps = fps
        self.sent = 0
        self.requests = 0
        self._mode = 'serve'
        self._generation = 0
        self._lock = threading.Lock()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):

            def log_message(self, *args: object) -> None:
                """Keep the test output quiet."""

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                """Stream frames until the mode or the generation changes."""
                server.stream_to(self)

        self._httpd = http.server.ThreadingHTTPServer(('127.0.0.1', 0), Handler)
        self._httpd.daemon_threads = True
        self.url = f'http://127.0.0.1:{self._httpd.server_address[1]}/stream.mjpg'
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    def __enter__(self) -> 'MjpegServer':
        """Start serving."""
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop serving and cut every stream."""
        self.set_mode('down')
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)

    def set_mode(self, mode: str, size: tuple[int, int] | None = None) -> None:
        """
        Switch to ``'serve'``, ``'stall'`` or ``'down'``, optionally changing the size.

        Parameters
        ----------
        mode : str
            The new mode.
        size : tuple of int, optional
            New ``(width, height)``; it applies to connections made after.

        """
        if mode not in ('serve', 'stall', 'down'):
            raise ValueError(f'unknown mode {mode!r}')
        with self._lock:
            if mode == 'down' or size is not None:
                # Open streams end: a new size needs a new connection (a new header).
                self._generation += 1
            if size is not None:
                self.size = size
            self._mode = mode

    def _state(self) -> tuple[str, int]:
        with self._lock:
            return self._mode, self._generation

    def _next_jpeg(self) -> bytes:
        with self._lock:
            serial, self.sent = self.sent, self.sent + 1
            width, height = self.size
        image = np.full((height, width, 3), frame_level(serial), np.uint8)
        ok, data = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok
        return data.tobytes()

    def stream_to(self, handler: http.server.BaseHTTPRequestHandler) -> None:
        """
        Serve one client connection (runs in the handler's thread).

        Parameters
        ----------
        handler : http.server.BaseHTTPRequestHandler
            The request.

        """
        with self._lock:
            self.requests += 1
        mode, generation = self._state()
        if mode == 'down':
            handler.send_error(503, 'camera down')
            return
        handler.send_response(200)
        handler.send_header('Content-Type', f'multipart/x-mixed-replace;boundary={BOUNDARY}')
        handler.send_header('Cache-Control', 'no-cache')
        handler.end_headers()
        period = 1.0 / self.fps
        try:
            while True:
                mode, current = self._state()
                if current != generation:
                    return
                if mode == 'stall':
                    time.sleep(0.02)
                    continue
                jpeg = self._next_jpeg()
                handler.wfile.write(
                    f'--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n'
                    f'Content-Length: {len(jpeg)}\r\n\r\n'.encode() + jpeg + b'\r\n')
                handler.wfile.flush()
                time.sleep(period)
        except (BrokenPipeError, ConnectionResetError, socket.timeout):
            return
        finally:
            # Cut the connection at once (no lingering keep-alive).
            handler.close_connection = True
