"""Shadow test on known answers: a car keeps its dark untextured shadow, cars abreast are cut."""

import cv2
import numpy as np
from vspeed_ros.core.motion import motion_evidence
from vspeed_ros.core.motion.motion_evidence import MotionEvidence
from vspeed_ros.core.motion.shadows import is_shadow, ShadowTest
from vspeed_ros.core.motion.vehicle_hulls import vehicle_hulls

H, W = 120, 200
#: The two parts across the motion (along u): rows of each, the road between them.
UPPER, LOWER = slice(20, 50), slice(58, 88)
COLS = slice(60, 110)


def road(seed: int = 0, shape: tuple[int, int] = (H, W)) -> np.ndarray:
    """Return an asphalt-like background: grey 110 with a fine texture (std about 12)."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 1.0)
    return (110.0 + 12.0 * noise / noise.std()).clip(0, 255)


def car(seed: int) -> np.ndarray:
    """Return a car's paint and glass: a grey body with dark windows and a light roof."""
    rng = np.random.default_rng(seed)
    h, w = UPPER.stop - UPPER.start, COLS.stop - COLS.start
    paint = np.full((h, w), 70.0) + rng.normal(0.0, 2.0, (h, w))
    paint[4:12, 8:22] = 25.0          # windows
    paint[4:12, 28:42] = 25.0
    paint[14:18, :] = 160.0           # roof edge, chrome
    paint[22:27, 3:9] = 200.0         # lights
    paint[22:27, w - 9:w - 3] = 200.0
    return paint


def _scene(lower: str) -> tuple[np.ndarray, ...]:
    """Return marks, regions, flow, body, frame and background: a car above, ``lower`` below."""
    background = road()
    frame = background.copy()
    frame[UPPER, COLS] = car(1)
    if lower == 'car':
        frame[LOWER, COLS] = car(2)
    else:
        # The shadow: half the light on the road, soft-edged (a penumbra of 2 px).
        shade = np.zeros((H, W), np.float32)
        shade[LOWER, COLS] = 1.0
        shade = cv2.GaussianBlur(shade, (0, 0), 1.0)
        frame = frame * (1.0 - 0.5 * shade)
    marks = np.zeros((H, W), np.uint8)
    marks[UPPER, COLS] = 255
    marks[LOWER, COLS] = 255
    # One region over both (the closing's join); the road between them is no body.
    regions = np.zeros_like(marks)
    regions[UPPER.start:LOWER.stop, COLS] = 255
    flow = np.zeros((H, W, 2), np.float32)
    flow[..., 0] = 2.0
    return (marks, regions, flow, marks.copy(), frame.clip(0, 255).astype(np.uint8),
            background.clip(0, 255).astype(np.uint8))


def _values(frame: np.ndarray, background: np.ndarray, rows: slice) -> tuple[np.ndarray, ...]:
    """Return the grey levels and gradient magnitudes of one part in the frame and background."""
    def gradient(image: np.ndarray) -> np.ndarray:
        image = image.astype(np.float32)
        return np.hypot(cv2.Sobel(image, cv2.CV_32F, 1, 0), cv2.Sobel(image, cv2.CV_32F, 0, 1))
    return (frame[rows, COLS].ravel(), background[rows, COLS].ravel(),
            gradient(frame)[rows, COLS].ravel(), gradient(background)[rows, COLS].ravel())


def test_a_dark_untextured_part_is_a_shadow_and_a_car_is_not():
    *_, frame, background = _scene('shadow')
    assert is_shadow(*_values(frame, background, LOWER))
    assert not is_shadow(*_values(frame, background, UPPER))
    # A dark car with its windows and lines, darker than the road everywhere,
    # hides the road's texture: no shadow.
    dark = frame.copy()
    dark[LOWER, COLS] = np.clip(car(3) * 0.6, 0, 90).astype(np.uint8)
    assert not is_shadow(*_values(dark, background, LOWER))
    # Lighter than the road, or black, or the road itself: no shadow.
    light = np.clip(background.astype(np.float64) * 1.3, 0, 255).astype(np.uint8)
    assert not is_shadow(*_values(light, background, LOWER))
    black = np.full_like(background, 8)
    assert not is_shadow(*_values(black, background, LOWER))
    assert not is_shadow(*_values(background, background, LOWER))
    assert not is_shadow(*(np.zeros(0),) * 4)


def test_a_car_is_not_cut_from_its_shadow():
    marks, regions, flow, body, frame, background = _scene('shadow')
    # Without the shadow test the shadow is cut off as a vehicle abreast.
    assert len(vehicle_hulls(marks, regions, flow, body=body)[1]) == 1
    mask, cuts = vehicle_hulls(marks, regions, flow, body=body,
                               shadow=ShadowTest(frame, background))
    assert cuts == []
    assert cv2.connectedComponents(mask)[0] - 1 == 1
    # The background may come from a function, called only when a part is tested.
    calls = []
    lazy = ShadowTest(frame, lambda: calls.append(1) or background)
    assert vehicle_hulls(marks, regions, flow, body=body, shadow=lazy)[1] == []
    assert calls == [1]


def test_two_textured_cars_abreast_are_cut():
    marks, regions, flow, body, frame, background = _scene('car')
    mask, cuts = vehicle_hulls(marks, regions, flow, body=body,
                               shadow=ShadowTest(frame, background))
    assert len(cuts) == 1
    assert UPPER.stop <= cuts[0].c <= LOWER.start
    # No background model yet: no shadow known, the cut stands.
    assert len(vehicle_hulls(marks, regions, flow, body=body,
                             shadow=ShadowTest(frame, lambda: None))[1]) == 1


def _moving(lower: str, frames: int = 80, speed: int = 8, gap: int = 8, width: int = 480
            ) -> list[np.ndarray]:
    """Return the motion masks of a car and ``lower`` (its shadow, or a car) driving by."""
    evidence = MotionEvidence()
    background = road(shape=(H, width))
    upper, below = car(1), car(2)
    length = COLS.stop - COLS.start
    rows = slice(UPPER.stop + gap, UPPER.stop + gap + UPPER.stop - UPPER.start)
    masks = []
    for k in range(frames):
        frame = background.copy()
        flow = np.zeros((H, width, 2), np.float32)
        start = -length + speed * (k - 20)
        a, b = max(start, 0), min(start + length, width)
        if k >= 20 and b > a:
            frame[UPPER, a:b] = upper[:, a - start:b - start]
            if lower == 'car':
                frame[rows, a:b] = below[:, a - start:b - start]
            else:
                frame[rows, a:b] *= 0.5
            flow[UPPER, a:b, 0] = speed
            flow[rows, a:b, 0] = speed
        gray = frame.clip(0, 255).astype(np.uint8)
        masks.append(evidence.process(flow, cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)))
    return masks


def test_the_motion_evidence_keeps_a_car_whole_with_its_shadow_and_cuts_cars_abreast(
        monkeypatch):
    def shapes(lower: str) -> list[int]:
        # Fully in view from frame 27 on: a few frames for the cut to last.
        return [cv2.connectedComponents(mask)[0] - 1 for mask in _moving(lower)[35:70]]
    # At 480 px wide the foreground is closed over gaps of 10 px (W / 48): one
    # region over the two rows of the scene.
    assert shapes('shadow') == [1] * 35
    assert shapes('car') == [2] * 35
    # It is the shadow test that keeps the shadow on its car.
    monkeypatch.setattr(motion_evidence, 'ShadowTest', lambda gray, background: None)
    assert shapes('shadow') == [2] * 35
