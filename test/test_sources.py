"""Tests of vspeed_ros.core.intake.sources: files, image folders, live sources with reconnects."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from vspeed_ros.core.intake.decoder import drop_spares, spare_pid
from vspeed_ros.core.intake.sources import DeviceSource, ImageSequenceSource, LiveSource, \
    open_source, prepare_image, SourceError, StreamSource, VideoFileSource

FPS = 25.0
N_FRAMES = 10


def _level(image: np.ndarray) -> int:
    """Frame number encoded as brightness 20 * k (JPEG-safe)."""
    return int(round(float(image.mean()) / 20.0))


@pytest.fixture
def video(tmp_path) -> Path:
    path = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), FPS, (64, 48))
    for k in range(N_FRAMES):
        writer.write(np.full((48, 64, 3), 20 * k, np.uint8))
    writer.release()
    return path


def test_video_stamps_are_presentation_times(video):
    source = open_source(str(video))
    assert isinstance(source, VideoFileSource) and source.fps == FPS
    frames = list(source)
    assert [f.index for f in frames] == list(range(N_FRAMES))
    assert [_level(f.image) for f in frames] == list(range(N_FRAMES))
    np.testing.assert_allclose([f.stamp for f in frames], np.arange(N_FRAMES) / FPS, atol=1e-9)
    assert source.frames_read == N_FRAMES and source.dropped == 0


def test_video_start_end_frames(video):
    frames = list(VideoFileSource(video, start_frame=3, end_frame=7))
    assert [f.index for f in frames] == [3, 4, 5, 6]
    assert [_level(f.image) for f in frames] == [3, 4, 5, 6]
    np.testing.assert_allclose([f.stamp for f in frames], np.arange(3, 7) / FPS, atol=1e-9)


def test_video_loop_keeps_stamps_increasing_and_never_repeats(video):
    source = VideoFileSource(video, loop=True, start_frame=2, end_frame=5)
    frames = []
    for frame in source:
        frames.append(frame)
        if len(frames) == 9:
            source.stop()
    assert [_level(f.image) for f in frames] == [2, 3, 4] * 3
    assert [f.index for f in frames] == list(range(2, 11))
    # Each pass follows the last one by one frame period: t = (2 + k) / fps.
    np.testing.assert_allclose([f.stamp for f in frames], (2 + np.arange(9)) / FPS, atol=1e-9)


def test_video_errors_name_the_file(tmp_path, video):
    with pytest.raises(SourceError, match='missing.avi: no such file'):
        VideoFileSource(tmp_path / 'missing.avi')
    text = tmp_path / 'notes.avi'
    text.write_text('not a video')
    with pytest.raises(SourceError, match='notes.avi'):
        VideoFileSource(text)
    with pytest.raises(SourceError, match='end_frame 2 must be'):
        VideoFileSource(video, start_frame=2, end_frame=2)
    with pytest.raises(SourceError, match='start_frame 50 is beyond'):
        list(VideoFileSource(video, start_frame=50))
    with pytest.raises(SourceError, match='nowhere: no such file'):
        open_source(str(tmp_path / 'nowhere'))
    with pytest.raises(SourceError, match='empty'):
        open_source('  ')


def test_image_folder_natural_order_and_glob(tmp_path):
    for k in (1, 2, 10):
        cv2.imwrite(str(tmp_path / f'img{k}.png'), np.full((4, 5, 3), k, np.uint8))
    (tmp_path / 'img3.png').write_bytes(b'broken')  # counted, skipped
    (tmp_path / 'readme.txt').write_text('ignored')
    source = open_source(str(tmp_path), fps=10.0)
    assert isinstance(source, ImageSequenceSource)
    frames = list(source)
    assert [int(f.image[0, 0, 0]) for f in frames] == [1, 2, 10]
    # Stamps index / fps; the unreadable img3 keeps its index 2.
    assert [f.index for f in frames] == [0, 1, 3]
    np.testing.assert_allclose([f.stamp for f in frames], [0.0, 0.1, 0.3])
    assert source.dropped == 1 and 'img3.png' in source.last_error
    globbed = list(open_source(str(tmp_path / 'img1*.png')))
    assert [int(f.image[0, 0, 0]) for f in globbed] == [1, 10]
    with pytest.raises(SourceError, match='no image files'):
        open_source(str(tmp_path / '*.jpg'))


def test_max_pixels_drops_and_counts(video):
    source = VideoFileSource(video, max_pixels=100)
    assert list(source) == []
    assert source.dropped == N_FRAMES and 'max_pixels=100' in source.last_error


class FakeCapture:
    """An OpenCV capture stand-in: opens or not, then returns scripted frames."""

    def __init__(self, frames, opened=True):
        self._frames = list(frames)
        self._opened = opened
        self._pts = 0.0
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self._opened

    def read(self):
        if not self._frames:
            return False, None
        item = self._frames.pop(0)
        if isinstance(item, str):  # 'dup': the previous frame again
            return True, np.zeros((2, 2, 3), np.uint8)
        self._pts += 40.0
        return True, item

    def get(self, prop):
        return self._pts if prop == cv2.CAP_PROP_POS_MSEC else 0.0

    def release(self):
        self.released = True


def test_live_source_reconnects_with_backoff_and_new_resolution():
    small = np.zeros((24, 32, 3), np.uint8)
    large = np.zeros((48, 64, 3), np.uint8)
    captures = [FakeCapture([], opened=False), FakeCapture([], opened=False),
                FakeCapture([large, large]), FakeCapture([], opened=False),
                FakeCapture([small, small, small])]
    opened = []

    def factory(target, api, params):
        assert target == 'rtsp://cam/stream' and api == cv2.CAP_FFMPEG
        assert params == [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 1500,
                          cv2.CAP_PROP_READ_TIMEOUT_MSEC, 2500]
        opened.append(captures[len(opened)])
        return opened[-1]

    clock = iter(np.arange(100.0, 200.0, 1.0))
    source = StreamSource('rtsp://cam/stream', open_timeout_s=1.5, read_timeout_s=2.5,
                          backoff_initial_s=0.5, backoff_max_s=1.5, capture_factory=factory,
                          clock=lambda: float(next(clock)))
    waits = []
    source.wait = lambda seconds: waits.append(seconds) or False
    assert not source.connected
    frames = []
    for frame in source:
        frames.append(frame)
        assert source.connected
        if len(frames) == 5:
            source.stop()
    assert [f.image.shape[1] for f in frames] == [64, 64, 32, 32, 32]
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [f.stamp for f in frames] == [100.0, 101.0, 102.0, 103.0, 104.0]
    assert source.reconnects == 1 and source.resolution_changes == 1
    # Two failed opens (0.5, 1.0), a pause after the drop (0.5), one failed open (0.5).
    assert waits == [0.5, 1.0, 0.5, 0.5]
    assert all(c.released for c in opened[:4])
    assert source.backoff_delay(5) == 1.5


def test_live_source_skips_repeated_frames():
    image = np.ones((2, 2, 3), np.uint8)
    capture = FakeCapture([image, 'dup', image])
    source = LiveSource('dev', api=cv2.CAP_V4L2, capture_factory=lambda *a: capture,
                        max_attempts=1)
    source.wait = lambda seconds: source.stop()
    frames = list(source)
    # 'dup' repeats the stream time of the previous frame: not yielded again.
    assert len(frames) == 2
    assert frames[1].stamp > frames[0].stamp


def test_live_source_gives_up_after_max_attempts():
    source = DeviceSource('/dev/video99', capture_factory=lambda *a: FakeCapture([], False),
                          max_attempts=3)
    source.wait = lambda seconds: False
    with pytest.raises(SourceError, match='/dev/video99: cannot open after 3'):
        list(source)


def test_stream_open_failure_names_the_url():
    # Port 9 (discard) on loopback refuses at once.
    source = StreamSource('http://127.0.0.1:9/none.mjpg', open_timeout_s=1.0,
                          read_timeout_s=1.0, max_attempts=1)
    with pytest.raises(SourceError, match='http://127.0.0.1:9/none.mjpg'):
        list(source)
    with pytest.raises(SourceError, match="unsupported scheme 'ftp'"):
        open_source('ftp://host/video')


def test_open_source_dispatch():
    assert isinstance(open_source('0'), DeviceSource)
    assert isinstance(open_source('/dev/video3'), DeviceSource)
    assert isinstance(open_source('rtsp://h/s'), StreamSource)


def test_prepare_image_sizes_and_gray():
    image = np.zeros((40, 80, 3), np.uint8)
    assert prepare_image(image) is image
    assert prepare_image(image, width=40).shape == (20, 40, 3)
    assert prepare_image(image, height=10).shape == (10, 20, 3)
    assert prepare_image(image, width=30, height=30, grayscale=True).shape == (30, 30)
    with pytest.raises(ValueError, match='>= 0'):
        prepare_image(image, width=-1)


def test_real_clip_stamps(shared_data):
    path = shared_data / 'traffic' / 'highway_cctv_320x240.avi'
    frames = list(VideoFileSource(path, end_frame=20))
    stamps = np.array([f.stamp for f in frames])
    assert len(frames) == 20 and frames[0].image.shape == (240, 320, 3)
    # 25 fps: presentation times 40 ms apart (this clip starts at 0.12 s).
    np.testing.assert_allclose(np.diff(stamps), 0.04, atol=1e-6)
    assert stamps[0] == pytest.approx(0.12)


@pytest.mark.parametrize('decoder', ['pyav', 'opencv'])
def test_variable_frame_rate_stamps_are_the_written_times(tmp_path, decoder):
    import fault_videos
    clip = fault_videos.variable_frame_rate(tmp_path)
    frames = list(VideoFileSource(clip, decoder=decoder))
    assert [f.index for f in frames] == list(range(len(fault_videos.VFR_TIMES)))
    # Gaps of 20 ms to 300 ms: each stamp within 1 ms of the time written.
    np.testing.assert_allclose([f.stamp for f in frames], fault_videos.VFR_TIMES, atol=1e-3)


def test_frames_changing_size_are_yielded_at_their_size(tmp_path):
    import fault_videos
    source = VideoFileSource(fault_videos.changing_size(tmp_path))
    frames = list(source)
    shapes = [f.image.shape for f in frames]
    # 6 + 6 written; MPEG-2 may lose the frame at the splice.
    assert shapes[0] == (48, 64, 3) and shapes[-1] == (72, 96, 3) and len(frames) >= 11
    assert shapes == sorted(shapes) and source.resolution_changes == 1
    stamps = [f.stamp for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_fault_clip_decoded_by_pyav_and_a_crash_of_opencv_contained(shared_data):
    from vspeed_ros.core.intake.decoder import DecoderCrash
    clip = shared_data / 'faults' / 'bgslibrary_demo_48x48.avi'
    frames = list(VideoFileSource(clip))
    assert len(frames) == 51 and frames[0].image.shape == (48, 48, 3)
    np.testing.assert_allclose([f.stamp for f in frames], np.arange(51) / 15.0, atol=1e-9)
    # OpenCV's bundled FFmpeg corrupts the heap on this file: its child dies, we do not.
    # Where it dies depends on the allocator (frame 0 here, after the last frame on the CI
    # machine), so the message must name the frame after the last one we were given.
    got = []
    crashed = r'bgslibrary_demo_48x48.avi: opencv decoder killed by signal \d+ \(SIG\w+\)'
    with pytest.raises(DecoderCrash, match=crashed + r' at frame \d+') as crash:
        for frame in VideoFileSource(clip, decoder='opencv'):
            got.append(frame)
    assert f'at frame {len(got)}' in str(crash.value) and len(got) <= 51
    assert all(f.image.shape == (48, 48, 3) for f in got)


def test_stream_decoder_crash_reconnects_with_backoff():
    import os
    import signal

    from mjpeg_server import MjpegServer
    with MjpegServer(size=(64, 48), fps=20.0) as server:
        source = StreamSource(server.url, open_timeout_s=2.0, read_timeout_s=2.0,
                              backoff_initial_s=0.2)
        waits, spares = [], []
        real_wait = source.wait

        def wait(seconds: float) -> bool:
            waits.append(seconds)
            spares.append(spare_pid())
            return real_wait(seconds)
        source.wait = wait
        frames, pids = [], []
        for frame in source:
            frames.append(frame)
            pid = source.capture.pid
            if len(frames) == 5:
                pids.append(pid)
                os.kill(pid, signal.SIGSEGV)
            if len(frames) == 10:
                pids.append(pid)
                source.stop()
    drop_spares()
    assert source.reconnects == 1 and pids[0] != pids[1]
    # The reconnect's child was started at the crash, before the backoff.
    assert spares[0] == pids[1]
    assert 'killed by signal 11 (SIGSEGV)' in source.last_error
    # The pause after the crash is the backoff's first step.
    assert waits[0] == pytest.approx(0.2)
    stamps = [f.stamp for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_decoder_child_needs_no_ros_libraries(video, monkeypatch):
    # The ROS wheels' bootstrap re-executes Python once with LD_LIBRARY_PATH set;
    # a child that inherits the "done" flag without the path cannot load rclpy.
    # The decoder child imports no ROS module, so it decodes all the same.
    monkeypatch.setenv('_ROS_WHEELS_BOOTSTRAP_COMPLETE', '1')
    monkeypatch.delenv('LD_LIBRARY_PATH', raising=False)
    frames = list(VideoFileSource(video))
    assert [_level(f.image) for f in frames] == list(range(N_FRAMES))
