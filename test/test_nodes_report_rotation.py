"""
speed_node on a long run: the report rotates every report.max_vehicles vehicles, CSV appended.

A synthetic stream of blob tables (one box at a time crossing at exactly
4 px per frame for 15 frames, then 25 empty frames, so that each box is one
vehicle) is fed to a :class:`SpeedNode` in-process, 1000 frames, 25
vehicles, with ``report.max_vehicles = 10``. Known answer: report-0001.json
and report-0002.json hold vehicles 1-10 and 11-20, report.json 21-25, each
a complete DESIGN.md report; the CSV has all 25 rows once; the node never
holds more than 10 finished vehicles; every speed is 160 px/s.
"""

import csv
import json

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.output.report import validate_report
from vspeed_ros.ros.speed_node import SpeedNode

CYCLE, VISIBLE, VEHICLES, FPS = 40, 15, 25, 40.0


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _blobs(frame: int) -> np.ndarray:
    """Return the blob table of a frame: a 20x10 box at 4 px/frame while visible."""
    k = frame % CYCLE
    if k >= VISIBLE:
        return np.zeros(0, BLOB_DTYPE)
    table = np.zeros(1, BLOB_DTYPE)
    x0 = 20.0 + 4.0 * k
    table[0] = (x0 + 10, 50, x0, 45, 20, 10, 200, 4, 0, 0)
    return table


def test_report_rotates_and_csv_appends(tmp_path, context):
    report = tmp_path / 'report.json'
    node = SpeedNode(context=context, subscribe=False, parameter_overrides=[
        Parameter('report.path', value=str(report)),
        Parameter('report.max_vehicles', value=10)])
    most = 0
    try:
        for frame in range(CYCLE * VEHICLES):
            header = Header(frame_id='camera')
            ns = round(frame / FPS * 1e9)
            header.stamp.sec, header.stamp.nanosec = divmod(ns, 1_000_000_000)
            node.process_blobs(_blobs(frame), header, frame)
            most = max(most, len(node.vehicles_done))
    finally:
        node.destroy_node()
    assert most <= 10
    assert node.vehicles_total == VEHICLES and node.parts_written == 2
    parts = [tmp_path / 'report-0001.json', tmp_path / 'report-0002.json', report]
    ids = []
    for path, expected in zip(parts, (range(1, 11), range(11, 21), range(21, 26))):
        data = json.loads(path.read_text())
        validate_report(data)
        assert [v['id'] for v in data['vehicles']] == list(expected)
        for vehicle in data['vehicles']:
            assert vehicle['speed_mps'] == pytest.approx(4.0 * FPS, rel=1e-3)
        ids += [v['id'] for v in data['vehicles']]
    assert not (tmp_path / 'report-0003.json').exists()
    with open(report.with_suffix('.csv'), newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [int(row['id']) for row in rows] == ids == list(range(1, VEHICLES + 1))
