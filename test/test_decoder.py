"""Tests of the contained decoder: frames lent as views, swscale's BGR, bottom-up pictures."""

import os
import signal
import time

import av
import cv2
import fault_videos
import numpy as np
import pytest

from vspeed_ros.core.intake.decoder import DecoderCrash, DecoderProcess, drop_spares, \
    spare_pid, start_ahead
from vspeed_ros.core.intake.sources import VideoFileSource


def _read_all(process: DecoderProcess) -> list:
    """Return every ``(image, index, time)`` of a decoder process, then close it."""
    with process:
        process.wait_open()
        items = []
        while (item := process.read()) is not None:
            items.append(item)
    return items


def _maps_library(pid: int, name: str, within_s: float = 20.0) -> bool:
    """Tell whether process ``pid`` maps a library named ``name`` within ``within_s``."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        with open(f'/proc/{pid}/maps') as maps:
            if name in maps.read():
                return True
        time.sleep(0.02)
    return False


def _wait_dead(pid: int) -> None:
    """Wait until child ``pid`` is a zombie (killed, not yet reaped)."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        with open(f'/proc/{pid}/stat') as stat:
            if stat.read().rsplit(')', 1)[1].split()[0] == 'Z':
                return
        time.sleep(0.01)
    raise AssertionError(f'child {pid} did not die')


@pytest.mark.parametrize('backend, library', [('pyav', 'libavcodec'), ('opencv', 'cv2')])
def test_a_child_started_ahead_waits_ready_and_is_taken(tmp_path, backend, library):
    # start_ahead's child imports its backend before any configuration comes; the
    # next decoder of that backend takes it (same pid), once, and decodes as a cold one.
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24')
    try:
        start_ahead(backend)
        pid = spare_pid(backend)
        start_ahead(backend)  # one waits already: nothing new
        assert pid is not None and spare_pid(backend) == pid
        assert _maps_library(pid, library)
        process = DecoderProcess(str(clip), backend=backend)
        assert process.pid == pid and spare_pid(backend) is None
        items = _read_all(process)
        assert [index for _, index, _ in items] == list(range(fault_videos.FRAMES))
        for image, index, _ in items:
            np.testing.assert_array_equal(image, fault_videos.level_frame(index))
        assert DecoderProcess(str(clip), backend=backend).pid != pid
    finally:
        drop_spares()


def test_a_dead_spare_or_one_of_another_environment_is_not_taken(tmp_path, monkeypatch):
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24')
    try:
        start_ahead()
        dead = spare_pid()
        os.kill(dead, signal.SIGKILL)
        _wait_dead(dead)
        process = DecoderProcess(str(clip))
        assert process.pid != dead and len(_read_all(process)) == fault_videos.FRAMES
        # A spare started before the environment changed would decode in the old one.
        start_ahead()
        stale = spare_pid()
        monkeypatch.setenv('VSPEED_TEST_CHANGED', '1')
        process = DecoderProcess(str(clip))
        assert process.pid != stale and len(_read_all(process)) == fault_videos.FRAMES
    finally:
        drop_spares()


def test_a_looping_file_starts_its_next_pass_child_during_the_pass(tmp_path):
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24')
    source = VideoFileSource(clip, loop=True)
    seen = []
    try:
        for count, frame in enumerate(source.frames()):
            seen.append((source.decoder_pid, spare_pid()))
            np.testing.assert_array_equal(frame.image,
                                          fault_videos.level_frame(count % fault_videos.FRAMES))
            if count == 2 * fault_videos.FRAMES + 1:
                source.stop()
    finally:
        drop_spares()
    passes = [seen[k * fault_videos.FRAMES] for k in range(3)]
    # Each pass's child is the spare its previous pass started.
    assert passes[1][0] == passes[0][1] and passes[2][0] == passes[1][1]
    assert len({pid for pid, _ in passes}) == 3


def test_kept_frames_are_intact_past_the_ring(tmp_path):
    # 12 lossless frames through a 4-slot ring, all kept: the first 2 are lent
    # as views of their slots, the rest copied; none is overwritten by a later
    # one, and all are intact after the process closed (views keep the ring mapped).
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24')
    items = _read_all(DecoderProcess(str(clip), slots=4))
    assert [index for _, index, _ in items] == list(range(fault_videos.FRAMES))
    for k, (image, _, _) in enumerate(items):
        np.testing.assert_array_equal(image, fault_videos.level_frame(k))


def test_frames_dropped_by_the_reader_give_their_slots_back(tmp_path):
    # A reader that keeps nothing gets a clip many times the ring through.
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24',
                                  frames=60)
    levels = []
    with DecoderProcess(str(clip), slots=2) as process:
        process.wait_open()
        while (item := process.read()) is not None:
            levels.append(int(item[0][40, 60, 0]))
    assert levels == [20 * (k % 12) for k in range(60)]


def test_frames_decoded_before_a_crash_are_not_lost_with_it(tmp_path):
    # The child is stopped at varying moments of a batch, then killed: every frame it
    # decoded before the one it was on comes out intact (sent, or read back from the
    # journal block), in order, and then the crash naming that frame.
    size, frames = (320, 240), 140
    clip = fault_videos.pyav_clip(tmp_path / 'raw.avi', 'rawvideo', pix_fmt='bgr24',
                                  size=size, frames=frames)
    from_journal = 0
    for attempt in range(40):
        process = DecoderProcess(str(clip), slots=16)
        with process:
            process.wait_open()
            items = [process.read()]
            time.sleep(0.0005 * attempt)
            os.kill(process.pid, signal.SIGSTOP)
            # The signal is asynchronous: read the journal once the child has stopped.
            assert os.WIFSTOPPED(os.waitpid(process.pid, os.WUNTRACED)[1])
            decoding, journaled = process.decoding_index(), process.journaled()
            os.kill(process.pid, signal.SIGKILL)
            with pytest.raises(DecoderCrash) as crash:
                while (item := process.read()) is not None:
                    items.append(item)
        indices = [index for _, index, _ in items]
        # The frame it was on may have been journaled already (stopped before the next
        # mark): then the crash names the one after it.
        assert indices in (list(range(decoding)), list(range(decoding + 1)))
        assert f'killed by signal 9 (SIGKILL) at frame {len(indices)}' in str(crash.value)
        for image, index, _ in items:
            np.testing.assert_array_equal(image, fault_videos.level_frame(index, *size))
        from_journal = max(from_journal, journaled)
        if from_journal and decoding < frames - 1:
            break
    assert from_journal > 0


def test_bottom_up_avi_frames_come_out_upright(shared_data):
    # The shared clip is uncompressed BGR stored bottom-up (negative line size):
    # PyAV's own conversion to an array gives the upright picture.
    clip = shared_data / 'faults' / 'bgslibrary_demo_48x48.avi'
    with av.open(str(clip)) as container:
        expected = [f.to_ndarray(format='bgr24') for f in container.decode(video=0)]
    frames = list(VideoFileSource(clip))
    assert len(frames) == len(expected) == 51
    for frame, image in zip(frames, expected):
        np.testing.assert_array_equal(frame.image, image)
    # Not symmetric: a flipped picture would fail the comparison above.
    assert not np.array_equal(expected[0], expected[0][::-1])


def _textured_clip(path, size, colorspace=None):
    """Write 6 frames of blurred colour noise with libx264 (yuv420p); return the path."""
    rng = np.random.default_rng(7)
    with av.open(str(path), 'w') as container:
        stream = container.add_stream('libx264', rate=25)
        stream.width, stream.height = size
        stream.pix_fmt = 'yuv420p'
        if colorspace is not None:
            stream.codec_context.colorspace = colorspace
        for k in range(6):
            image = cv2.GaussianBlur(rng.integers(0, 256, (size[1], size[0], 3), np.uint8),
                                     (3, 3), 0)
            frame = av.VideoFrame.from_ndarray(image, format='bgr24')
            frame.pts = k
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def _pyav_frames(path, fmt):
    """Return PyAV's own arrays of every frame of ``path`` in ``fmt``."""
    with av.open(str(path)) as container:
        return [f.to_ndarray(format=fmt) for f in container.decode(video=0)]


def test_frames_are_swscale_bgr_in_every_colorspace(tmp_path):
    # Untagged (BT.601) 4:2:0 H.264 at a size whose rows FFmpeg pads (100 px:
    # line sizes 128 and 64) and one it does not, BT.709-tagged 4:2:0 (which
    # OpenCV's COLOR_YUV2BGR_I420 would get wrong by up to 30 levels) and
    # full-range MJPEG are converted in the child by swscale, which honours the
    # tags: exactly PyAV's own BGR, the pixels every score was measured on.
    clips = [_textured_clip(tmp_path / 'noise100.mp4', (100, 60)),
             _textured_clip(tmp_path / 'noise64.mp4', (64, 48)),
             _textured_clip(tmp_path / 'bt709.mp4', (100, 60), colorspace=1),
             fault_videos.mjpg_avi(tmp_path / 'mjpg.avi')]
    for clip in clips:
        frames = [frame.image for frame in VideoFileSource(clip)]
        expected = _pyav_frames(clip, 'bgr24')
        assert len(frames) == len(expected) > 0
        for image, reference in zip(frames, expected):
            np.testing.assert_array_equal(image, reference)
