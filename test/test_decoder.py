"""Tests of the contained decoder's hand-over: frames lent as views, bottom-up pictures."""

import av
import fault_videos
import numpy as np

from vspeed_ros.core.intake.decoder import DecoderProcess
from vspeed_ros.core.intake.sources import VideoFileSource


def _read_all(process: DecoderProcess) -> list:
    """Return every ``(image, index, time)`` of a decoder process, then close it."""
    with process:
        process.wait_open()
        items = []
        while (item := process.read()) is not None:
            items.append(item)
    return items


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
