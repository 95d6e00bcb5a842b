"""Motion evidence on known answers: shake, swaying leaves, side-by-side and slow vehicles."""

import cv2
import numpy as np
import pytest
from scipy.ndimage import fourier_shift
from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.motion_evidence import camera_flow, fit_camera_motion, \
    image_noise_sigma, longest_dwell, MotionEvidence, split_by_direction
from vspeed_ros.core.motion.segmentation import MotionSegmenter
from vspeed_ros.core.pipeline.frame_pipeline import BlobStep, FlowStep

H, W = 120, 160
MIN_AREA = 40
#: The mode under test (the default is the seed's).
EVIDENCE = {'segmentation.mode': 'evidence'}


def texture(seed: int, shape: tuple[int, int] = (H, W), blur: float = 1.5) -> np.ndarray:
    """Return a smooth random grey texture, float32 in about [40, 215]."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), blur)
    return (128.0 + 60.0 * smooth / smooth.std()).clip(0, 255).astype(np.float32)


def shifted(image: np.ndarray, du: float, dv: float) -> np.ndarray:
    """Return an image translated by (du, dv) pixels (exact for a band-limited image)."""
    # A Fourier shift of the image padded by reflection, cropped back: no
    # interpolation kernel, whose phase-dependent blur would bias the answer.
    pad = 16
    padded = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_REFLECT)
    moved = np.fft.ifft2(fourier_shift(np.fft.fft2(padded), (dv, du))).real
    return moved[pad:-pad, pad:-pad].astype(np.float32)


def to_u8(image: np.ndarray) -> np.ndarray:
    """Round a float image to uint8."""
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def run(frames: list[np.ndarray], params: dict | None = None) -> tuple[list, BlobStep]:
    """Run flow and blobs (evidence mode, else defaults) over frames; return the blobs."""
    params = {**EVIDENCE, **(params or {})}
    flow_step, blob_step = FlowStep(params), BlobStep(params)
    out = []
    for frame in frames:
        flow = flow_step.process(frame)
        if flow is None:
            out.append(None)
            continue
        _, blobs = blob_step.process(flow, image=frame)
        out.append(blobs)
    return out, blob_step


def test_camera_flow_of_a_known_similarity():
    angle, scale, du, dv = 0.01, 1.002, 0.3, -0.2
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    transform = np.array([[c, -s, du], [s, c, dv]])
    flow = camera_flow(transform, (H, W))
    for u, v in ((0, 0), (W - 1, 0), (37, 81), (W - 1, H - 1)):
        moved = transform[:, :2] @ np.array([u, v]) + transform[:, 2]
        np.testing.assert_allclose(flow[v, u], moved - (u, v), atol=1e-4)


@pytest.mark.parametrize('shape', [(H, W), (480, 640)])
def test_camera_motion_of_a_shifted_textured_frame(shape):
    # 640x480 is fitted downscaled to 320x240 and scaled back.
    base = texture(1, shape=shape, blur=1.5 * shape[1] / W)
    transform, support = fit_camera_motion(to_u8(base), to_u8(shifted(base, 0.4, -0.25)))
    np.testing.assert_allclose(transform[:, 2], (0.4, -0.25), atol=0.05)
    np.testing.assert_allclose(transform[:, :2], np.eye(2), atol=2e-3)
    assert support > 0.8


def test_camera_motion_of_flat_frames_is_the_identity():
    flat = np.full((H, W), 100, np.uint8)
    transform, support = fit_camera_motion(flat, flat)
    np.testing.assert_array_equal(transform, [[1, 0, 0], [0, 1, 0]])
    assert support == 0.0


def test_noise_sigma_of_gaussian_noise_over_texture():
    rng = np.random.default_rng(2)
    for sigma in (2.0, 4.0):
        noisy = texture(3, blur=3.0) + sigma * rng.standard_normal((H, W)).astype(np.float32)
        assert image_noise_sigma(noisy) == pytest.approx(sigma, rel=0.15)


def test_static_textured_scene_under_shake_gives_no_blob_and_the_shake():
    base = texture(4, blur=3.0)
    rng = np.random.default_rng(5)
    # Correlated sub-pixel shake: an AR(1) walk of 0.3 px standard deviation.
    offsets, offset = [], np.zeros(2)
    for _ in range(40):
        offset = 0.8 * offset + 0.18 * rng.standard_normal(2)
        offsets.append(offset.copy())
    frames = [to_u8(shifted(base, *o)) for o in offsets]
    blobs, step = [], BlobStep(EVIDENCE)
    flow_step = FlowStep()
    shakes = []
    for frame in frames:
        flow = flow_step.process(frame)
        if flow is None:
            continue
        _, found = step.process(flow, image=frame)
        blobs.append(len(found))
        shakes.append(step.evidence.shake)
    assert sum(blobs) == 0
    # The first flow has no earlier frame to fit the camera motion against.
    given = np.diff(np.array(offsets), axis=0)[1:]
    np.testing.assert_allclose(np.array(shakes)[1:], given, atol=0.06)
    assert np.abs(given).max() > 0.3


def test_a_pan_resets_the_models_once():
    base = texture(6, shape=(H, W + 80))
    frames = [to_u8(base[:, 40:40 + W])] * 5 + [to_u8(base[:, 48:48 + W])] * 3
    _, step = run(frames)
    assert step.evidence.resets == 1


def swaying_scene(frames: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Render a road under noise beside leaves that sway 1.5 px at 0.7 Hz (25 fps)."""
    road = texture(7, blur=4.0) * 0.3 + 90.0
    leaves = texture(8, blur=1.0)
    rows = np.arange(H, dtype=np.float32)[:, None]
    out = []
    for k in range(frames):
        # The sway grows up the tree: a smooth, spatially varying displacement.
        amplitude = 1.5 * (1.0 - rows / H) * np.ones((1, W), np.float32)
        du = amplitude * np.sin(2 * np.pi * 0.7 * k / 25.0)
        map_u = (np.arange(W, dtype=np.float32)[None, :] - du).astype(np.float32)
        map_v = np.repeat(rows, W, axis=1).astype(np.float32)
        moved = cv2.remap(leaves, map_u, map_v, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        image = road.copy()
        image[:, :W // 2] = moved[:, :W // 2]
        image += 3.0 * rng.standard_normal((H, W)).astype(np.float32)
        out.append(to_u8(image))
    return out


def test_swaying_leaves_and_noise_give_no_blob_after_the_warm_up():
    frames = swaying_scene(140, np.random.default_rng(9))
    blobs, _ = run(frames)
    late = [len(b) for b in blobs[60:]]
    assert sum(late) == 0, late


def vehicle_scene(boxes_at, frames: int, textured: bool, seed: int = 11) -> list[np.ndarray]:
    """Render a static road with vehicles whose boxes (u0, v0, w, h) are boxes_at(k)."""
    road = texture(seed, blur=2.0) * 0.5 + 64.0
    body = texture(seed + 1, shape=(H, W), blur=1.0) if textured else None
    out = []
    for k in range(frames):
        image = road.copy()
        for u0, v0, w, h in boxes_at(k):
            u_int, v_int = int(np.floor(u0)), int(np.floor(v0))
            frac = u0 - u_int
            patch = (np.full((h, w), 220.0, np.float32) if body is None
                     else body[:h, :w] * 0.5 + 140.0)
            # Sub-pixel position: a linear blend of two integer placements.
            for du, weight in ((0, 1.0 - frac), (1, frac)):
                lo = u_int + du
                if weight == 0.0 or lo >= W or lo + w <= 0:
                    continue
                a, b = max(lo, 0), min(lo + w, W)
                region = image[v_int:v_int + h, a:b]
                region += weight * (patch[:, a - lo:b - lo] - region)
        out.append(to_u8(image))
    return out


def test_two_vehicles_side_by_side_at_the_same_speed_give_two_blobs():
    def boxes(k):
        if k < 20:
            return []
        u = -30.0 + 2.0 * (k - 20)
        return [(u, 30, 30, 22), (u, 58, 30, 22)]
    blobs, _ = run(vehicle_scene(boxes, 70, textured=True))
    counts = [len(b) for b in blobs[45:65]]
    assert counts == [2] * len(counts), counts
    for frame in blobs[45:65]:
        rows = sorted(frame['v'])
        assert rows[0] == pytest.approx(40.5, abs=3.0)
        assert rows[1] == pytest.approx(68.5, abs=3.0)


def test_a_slow_uniform_vehicle_gives_one_blob_on_it():
    def boxes(k):
        return [] if k < 100 else [(-40.0 + 1.0 * (k - 100), 40, 40, 24)]
    frames = 200
    blobs, _ = run(vehicle_scene(boxes, frames, textured=False))
    for k in range(150, frames):
        # A uniform body: its flow is strong only at its front and back edges.
        assert len(blobs[k]) == 1, (k, blobs[k])
        blob = blobs[k][0]
        u0, v0, w, h = boxes(k)[0]
        assert blob['x0'] + blob['w'] == pytest.approx(u0 + w, abs=3)
        assert blob['h'] == pytest.approx(h, abs=3)
        # The background model absorbs some of the rear (the pixels it has
        # seen longest unchanged): most of the body, never beyond it.
        assert 0.7 * w <= blob['w'] <= w + 3
        assert u0 <= blob['u'] <= u0 + w


def test_the_dwell_of_a_region_is_its_length_along_its_motion_over_its_speed():
    mask = np.zeros((H, W), np.uint8)
    flow = np.zeros((H, W, 2), np.float32)
    mask[40:64, 20:60] = 255                    # 40 px along u, 24 along v
    flow[40:64, 20:60] = (0.5, 0.0)
    r = (flow ** 2).sum(axis=2)
    assert longest_dwell(mask, flow, r) == pytest.approx(80.0)
    flow[40:64, 20:60] = (0.0, -2.0)            # along v: 24 px at 2 px/frame
    assert longest_dwell(mask, flow, (flow ** 2).sum(axis=2)) == pytest.approx(12.0)
    # A second, slower region dwells longest; one under 0.1 px/frame is noise.
    mask[80:100, 100:110] = 255
    flow[80:100, 100:110] = (0.0, 0.25)
    assert longest_dwell(mask, flow, (flow ** 2).sum(axis=2)) == pytest.approx(80.0)
    flow[80:100, 100:110] = (0.0, 0.05)
    assert longest_dwell(mask, flow, (flow ** 2).sum(axis=2)) == pytest.approx(12.0)
    assert longest_dwell(np.zeros((H, W), np.uint8), flow, r) == 0.0


def test_the_dwell_of_a_textured_vehicle_is_measured_from_its_flow():
    # 40 px long at 1 px/frame: each pixel stays covered 40 frames.
    w, speed, start = 40, 1.0, 150

    def boxes(k):
        return [] if k < start else [(-w + speed * (k - start), 40, w, 24)]

    _, step = run(vehicle_scene(boxes, start + 120, textured=True),
                  {'segmentation.evidence.dwell_factor': 20.0})
    assert step.evidence.dwell == pytest.approx(w / speed, rel=0.15)


def test_the_learning_rate_is_held_under_the_dwell():
    evidence = MotionEvidence(dwell_factor=20.0)
    evidence._bg_frames = 400                   # MOG2's schedule: 1 / 500
    evidence.dwell = 80.0
    assert evidence._learning_rate() == pytest.approx(1.0 / 1600.0)
    evidence.dwell = 10.0                       # 1 / 200: the schedule is slower
    assert evidence._learning_rate() is None
    evidence.dwell = 1e6                        # never under 1 / (4 histories)
    assert evidence._learning_rate() == pytest.approx(1.0 / 2000.0)
    evidence.dwell = 80.0
    evidence._bg_frames = 1                     # the first frame is the model
    assert evidence._learning_rate() is None
    assert MotionEvidence()._learning_rate() is None    # off by default


def test_a_lane_of_look_alike_slow_vehicles_stays_whole():
    # Identical slow vehicles one after another: without the selective update
    # the background model learns their colour as a second road mode and
    # takes the later ones for background.
    gap, speed, w = 70, 1.0, 40

    def boxes(k):
        out = []
        for n in range(6):
            start = 20 + n * gap
            if k >= start:
                out.append((-w + speed * (k - start), 40, w, 24))
        return [b for b in out if b[0] < W]

    frames = 20 + 5 * gap + 60
    selective = {'segmentation.evidence.selective': True}
    blobs, _ = run(vehicle_scene(boxes, frames, textured=False), selective)
    last_start = 20 + 5 * gap
    for k in range(last_start + 50, frames):
        u0, _, _, _ = boxes(k)[-1]
        mine = [b for b in blobs[k] if b['x0'] <= u0 + w and b['x0'] + b['w'] >= u0]
        assert len(mine) == 1, (k, blobs[k])
        assert mine[0]['w'] >= w - 4, (k, mine[0])
    # The switch is the difference: learning the vehicles loses the rear.
    plain, _ = run(vehicle_scene(boxes, frames, textured=False))
    widths = [max((b['w'] for b in plain[k]), default=0)
              for k in range(last_start + 50, frames)]
    assert min(widths) < w - 8, widths


def test_an_exposure_ramp_with_a_bent_tone_curve_gives_no_blob():
    # Auto-exposure: over 20 frames the frame darkens to half and its tone
    # curve bends (a gamma of 1.4): no gain alone describes it.
    base = texture(12, blur=3.0)
    frames = []
    for k in range(60):
        ramp = min(max((k - 20) / 20.0, 0.0), 1.0)
        gain, gamma = 1.0 - 0.5 * ramp, 1.0 + 0.4 * ramp
        frames.append(to_u8(255.0 * gain * (base / 255.0) ** gamma))
    blobs, step = run(frames)
    counts = [len(b) for b in blobs[1:]]
    assert sum(counts) == 0, counts
    assert step.evidence.global_resets == 0


def test_a_light_switched_over_the_whole_view_resets_the_background_once():
    # The scene itself changes everywhere at once (not a tone curve): no
    # vehicle covers half the view, so the model learns the scene anew.
    first, second = texture(13, blur=3.0), texture(14, blur=3.0)
    frames = [to_u8(first)] * 20 + [to_u8(second)] * 20
    blobs, step = run(frames)
    assert step.evidence.global_resets == 1
    assert all(len(b) == 0 for b in blobs[25:])


def test_a_region_whose_flow_runs_both_ways_is_cut_in_two():
    # Two vehicles passing each other touch: one region, flow +3 and -3 px/frame.
    mask = np.zeros((H, W), np.uint8)
    mask[40:60, 30:110] = 255
    flow = np.zeros((H, W, 2), np.float32)
    flow[40:60, 30:70, 0] = 3.0
    flow[40:60, 70:110, 0] = -3.0
    blobs = find_blobs(split_by_direction(mask, flow), flow, min_area=MIN_AREA)
    assert len(blobs) == 2
    np.testing.assert_allclose(sorted(blobs['flow_u']), [-3.0, 3.0])
    # One direction (a single vehicle, faster at one end) is left whole.
    flow[40:60, 70:110, 0] = 1.0
    np.testing.assert_array_equal(split_by_direction(mask, flow), mask)


def test_seed_mode_is_the_seed_rule_on_a_hand_computed_frame():
    # |V|^2 of 1 everywhere but a 3x3 patch of 9: frame mean (91 * 1 + 9 * 9) / 100 = 1.72,
    # threshold 0.5 * 1.72 = 0.86 <= 1: every pixel moves on the first frame.
    magnitude = np.ones((10, 10), np.float32)
    magnitude[2:5, 2:5] = 9.0
    flow = np.zeros((10, 10, 2), np.float32)
    flow[:, :, 0] = np.sqrt(magnitude)
    params = {'segmentation.mode': 'seed', 'segmentation.median_size': 1,
              'segmentation.close_size': 0, 'segmentation.open_size': 0,
              'segmentation.floor': 0.0, 'blobs.min_area': 1}
    step = BlobStep(params)
    assert step.evidence is None
    mask, _ = step.process(flow)
    assert (mask == 255).all()
    # Second frame: 9 only in the patch, 0 elsewhere: m_2 = 0.81, M_2 = (1.72 + 0.81) / 2
    # = 1.265, threshold 0.6325: exactly the patch moves.
    magnitude[:] = 0.0
    magnitude[2:5, 2:5] = 9.0
    flow[:, :, 0] = np.sqrt(magnitude)
    mask, blobs = step.process(flow)
    assert step.segmenter.threshold == pytest.approx(0.6325, abs=1e-5)
    expected = np.zeros((10, 10), np.uint8)
    expected[2:5, 2:5] = 255
    np.testing.assert_array_equal(mask, expected)
    assert len(blobs) == 1 and blobs[0]['area'] == 9
    # The seed mode is MotionSegmenter as it was: the same two frames, the same masks.
    reference = MotionSegmenter(median_size=1, close_size=0, open_size=0, floor=0.0)
    reference.segment(np.ones((10, 10), np.float32) + 8.0 * (expected > 0))
    np.testing.assert_array_equal(reference.segment(flow), expected)


def test_evidence_without_an_image_uses_textured_flow_only():
    flow = np.zeros((H, W, 2), np.float32)
    evidence = MotionEvidence()
    # Two still frames are the noise history; then a region moves 3 px/frame.
    evidence.process(flow)
    evidence.process(flow)
    flow[40:60, 50:90, 0] = 3.0
    mask = evidence.process(flow)
    blobs = find_blobs(mask, flow, min_area=MIN_AREA)
    assert len(blobs) == 1
    assert blobs[0]['x0'] == pytest.approx(50, abs=2) and blobs[0]['w'] == pytest.approx(40, abs=4)


@pytest.mark.parametrize('bad', [
    {'noise_frames': 0.5}, {'floor': -1.0}, {'reset_px': 0.0}, {'median_size': 4},
    {'refine_fraction': 1.0}, {'background_history': 0}, {'confidence': float('nan')},
    {'dwell_factor': -1.0},
])
def test_bad_options_are_refused_with_their_name(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        MotionEvidence(**bad)


def test_bad_inputs_are_refused():
    evidence = MotionEvidence()
    with pytest.raises(ValueError, match='flow'):
        evidence.process(np.zeros((H, W), np.float32))
    with pytest.raises(ValueError, match='image'):
        evidence.process(np.zeros((H, W, 2), np.float32), np.zeros((H + 1, W), np.uint8))
    with pytest.raises(ValueError, match='uint8'):
        evidence.process(np.zeros((H, W, 2), np.float32), np.zeros((H, W), np.float32))


def test_flow_spread_around_a_vehicle_is_not_learnt_as_noise():
    # A vehicle (flow 3 px/frame) stands in the middle of a quiet scene; the
    # flow Horn-Schunck spreads around it (0.1 px/frame, r = 0.01 under the
    # floor) reaches 4 to 8 px from it, within W / 16 = 10 px. The noise
    # level B there is not learnt from it: it stays at the quiet scene's, so
    # a vehicle passing there later moves against that. 28 px away (beyond
    # W / 16) the same flow is learnt as those pixels' noise.
    rng = np.random.default_rng(3)
    evidence = MotionEvidence()
    for k in range(45):
        flow = (0.01 * rng.standard_normal((H, W, 2))).astype(np.float32)
        if k >= 5:
            flow[42:78, 64:96, 0] += np.float32(0.1)     # the spread, 4-8 px around
            flow[50:70, 72:88] = (3.0, 0.0)              # the vehicle
            flow[42:78, 116:150, 0] += np.float32(0.1)   # the same, 28 px away
        mask = evidence.process(flow)
        if k == 5:
            before = evidence._level.copy()
        if k >= 5:
            assert mask[54:66, 76:84].all() and not mask[:, 110:].any()
    level = evidence._level

    def spread(b):
        return np.r_[b[42:78, 64:68].ravel(), b[42:78, 92:96].ravel()]

    # Not one step there while the vehicle stood by.
    np.testing.assert_array_equal(spread(level), spread(before))
    assert spread(level).max() < 0.003
    # Beyond W / 16 the same flow is learnt: B towards its median r, 0.01.
    assert np.median(level[42:78, 116:150]) > 0.005
