"""A short Table 1 replica run rendered by simulate and measured by estimate."""

import json
from pathlib import Path

import pytest
from vspeed_ros.cli.estimate import main as estimate_main
from vspeed_ros.cli.simulate import main as simulate_main

# Run 3 of Table 1: 25.82 cm/s, the shortest run (95 frames of 160x120).
RUN = 'replica_single_3'
TRUE_MPS = 0.2582


@pytest.fixture(scope='module')
def estimated(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Render the run and return the estimate report of its extrinsics calibration."""
    out = tmp_path_factory.mktemp('replica_estimate')
    assert simulate_main([RUN, '-o', str(out)]) == 0
    report = out / 'report.json'
    # The defaults (the tracker's gate, noises and centroid height follow the
    # toy's own footprint) but for the background model's learning held under
    # the slow toy's dwell: MOG2's fast first-seconds learning otherwise takes
    # its rear in on this 95-frame clip (6.5 % slow; with it 0.04 %; the seed
    # mode 1.6 % fast; see docs/accuracy.md).
    params = out / 'toy.yaml'
    params.write_text('/**:\n  ros__parameters:\n    segmentation:\n'
                      '      evidence: {dwell_factor: 20.0}\n')
    assert estimate_main([str(out / 'video.avi'), '--calibration',
                          str(out / 'calibration_extrinsics.yaml'), '--report', str(report),
                          '--params', str(params), '--quiet']) == 0
    return json.loads(Path(report).read_text())


def test_replica_run_meets_the_issue_target(estimated: dict) -> None:
    vehicles = [v for v in estimated['vehicles'] if v['speed_mps'] is not None]
    assert len(vehicles) == 1
    vehicle, = vehicles
    assert abs((vehicle['heading_deg'] + 180.0) % 360.0 - 180.0) < 5.0
    # Issue 6 target for a replica vehicle: no error over 1.5 %.
    assert vehicle['speed_mps'] == pytest.approx(TRUE_MPS, rel=0.015)
    low, high = vehicle['speed_interval_mps']
    assert low < vehicle['speed_mps'] < high


def test_replica_live_speed_turns_stable(estimated: dict) -> None:
    vehicle, = [v for v in estimated['vehicles'] if v['speed_mps'] is not None]
    stable = [p for p in vehicle['trajectory'] if p['stable']]
    assert stable, 'the live speed never turned stable'
    # From its stable frame on, the live speed is within 2 sigma of the truth
    # on most frames (a uniform toy, rendered with exact truth).
    within = [abs(p['speed_mps'] - TRUE_MPS) <= 2.0 * p['speed_sigma_mps'] for p in stable]
    assert sum(within) >= 0.8 * len(within)
