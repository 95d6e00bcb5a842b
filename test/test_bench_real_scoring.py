"""
The scoring of ``bench/real.py`` on a tiny hand-made truth and report.

Every case has a known answer: found, false, ignored, duplicate, id switch,
the box margin and a malformed truth file. No file of ``bench/real_truth``
is read.
"""

import importlib.util
from pathlib import Path
import re

import pytest

REAL = Path(__file__).resolve().parents[1] / 'bench' / 'real.py'


def _load_real() -> object:
    spec = importlib.util.spec_from_file_location('bench_real', REAL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


real = _load_real()


def _truth() -> dict:
    return real.check_truth({
        'clip': 'tiny.avi', 'width': 120, 'height': 120, 'frames': [
            {'frame': 20, 'vehicles': [{'vid': 1, 'box': [10, 0, 20, 10]},
                                       {'vid': 2, 'box': [30, 0, 40, 10]}]},
            {'frame': 10, 'vehicles': [{'vid': 1, 'box': [0, 0, 10, 10]},
                                       {'vid': 2, 'box': [20, 0, 30, 10]}],
             'ignore': [[50, 50, 60, 60]]},
            {'frame': 30, 'vehicles': [{'vid': 1, 'box': [20, 0, 30, 10]},
                                       {'vid': 3, 'box': [0, 50, 10, 60]}]}]}, 'tiny')


def _track(tid: int, *points: tuple) -> dict:
    return {'id': tid, 'trajectory': [{'frame': f, 'u': u, 'v': v} for f, u, v in points]}


def _report() -> list:
    return [
        _track(1, (10, 5, 5), (15, 12, 5), (20, 15, 5)),    # vid 1 at 10 and 20
        _track(2, (10, 25, 5)),                             # vid 2 at 10 (box centre)
        _track(3, (10, 27, 7), (20, 35, 5)),                # duplicate at 10, vid 2 at 20
        _track(4, (10, 55, 55)),                            # in the ignore region
        _track(5, (10, 100, 100), (20, 100, 100)),          # false twice
        _track(7, (30, 5, 55), (40, 25, 5)),                # vid 3; frame 40 not annotated
    ]


def test_score_counts() -> None:
    """Found, on-vehicle, false, ignored, duplicate and id-switch counts are exact."""
    result = real.score(_truth(), _report(), margin=2.0)
    assert result['frames'] == 3
    assert result['vehicles'] == 3
    assert result['boxes'] == 6
    assert result['found'] == 5          # vid 1 at frame 30 is not found
    assert result['on_vehicle'] == 6
    assert result['false'] == 2
    assert result['ignored'] == 1
    assert result['duplicates'] == 1
    # vid 2: track 2 (nearest the centre) at frame 10, track 3 at frame 20.
    assert result['id_switches'] == 1
    assert result['recall'] == pytest.approx(5 / 6)
    assert result['precision'] == pytest.approx(6 / 8)


def test_score_per_frame() -> None:
    """Per frame: frames sorted, the box's track, the unfound box, the switch."""
    frames = real.score(_truth(), _report())['per_frame']
    assert [f['frame'] for f in frames] == [10, 20, 30]
    assert [b['track'] for b in frames[0]['boxes']] == [1, 2]
    assert frames[0]['duplicates'] == 1
    assert frames[1]['switches'] == [2]
    assert [b['found'] for b in frames[2]['boxes']] == [False, True]
    kinds = {p['id']: p['kind'] for p in frames[0]['points']}
    assert kinds == {1: 'on', 2: 'on', 3: 'on', 4: 'ignored', 5: 'false'}


def test_margin() -> None:
    """A point 1.5 px outside a box is on it with the 2 px margin, false with none."""
    truth = real.check_truth({'clip': 'c.avi', 'frames': [
        {'frame': 0, 'vehicles': [{'vid': 1, 'box': [0, 0, 10, 10]}]}]}, 'c')
    tracks = [_track(1, (0, 11.5, 5))]
    grown = real.score(truth, tracks, margin=2.0)
    assert (grown['found'], grown['on_vehicle'], grown['false']) == (1, 1, 0)
    exact = real.score(truth, tracks, margin=0.0)
    assert (exact['found'], exact['on_vehicle'], exact['false']) == (0, 0, 1)


def test_no_switch_across_a_gap() -> None:
    """A vehicle unfound on the frame between two finds counts no switch."""
    box = {'vid': 1, 'box': [0, 0, 10, 10]}
    truth = real.check_truth({'clip': 'c.avi', 'frames': [
        {'frame': f, 'vehicles': [box]} for f in (0, 5, 10)]}, 'c')
    result = real.score(truth, [_track(1, (0, 5, 5)), _track(2, (10, 5, 5))])
    assert (result['found'], result['id_switches']) == (2, 0)
    result = real.score(truth, [_track(1, (0, 5, 5)), _track(2, (5, 5, 5), (10, 5, 5))])
    assert (result['found'], result['id_switches']) == (3, 1)


def test_total() -> None:
    """Totals add the counts and recompute the rates."""
    one = real.score(_truth(), _report())
    both = real.total([one, one])
    assert (both['boxes'], both['found'], both['false']) == (12, 10, 4)
    assert both['recall'] == pytest.approx(5 / 6)


@pytest.mark.parametrize('document, message', [
    ([], 'expected a JSON object'),
    ({'clip': 'c.avi'}, 'no "frames"'),
    ({'clip': 'c.avi', 'frames': [{'frame': -1}]}, 'frames[0]'),
    ({'clip': 'c.avi', 'frames': [{'frame': 0, 'vehicles': [{'vid': 1, 'box': [1, 2, 3]}]}]},
     'frames[0].vehicles[0].box'),
    ({'clip': 'c.avi', 'frames': [{'frame': 0, 'ignore': [[5, 0, 1, 1]]}]}, 'frames[0].ignore[0]'),
    ({'clip': 'c.avi', 'frames': [{'frame': 0}, {'frame': 0}]}, 'annotated twice'),
])
def test_malformed_truth(document: object, message: str) -> None:
    """A malformed truth document is refused with a message naming the place."""
    with pytest.raises(real.RealError, match='^bad.json: .*' + re.escape(message)):
        real.check_truth(document, 'bad.json')
