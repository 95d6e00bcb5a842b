"""Node parameters: descriptors from the core schema, validated updates, --help, QoS."""

import os
import subprocess

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, ReliabilityPolicy
from std_msgs.msg import Header

from vspeed_ros.core.pipeline.params import PARAMS_BY_NAME
from vspeed_ros.ros import blob_node, flow_node, pipeline, speed_node
from vspeed_ros.ros.blob_node import BlobNode
from vspeed_ros.ros.flow_node import FlowNode
from vspeed_ros.ros.node_common import format_parameters, parameter_descriptor, \
    qos_from_values
from vspeed_ros.ros.speed_node import SpeedNode


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture
def flow(context):
    """Yield a flow node with default parameters."""
    node = FlowNode(context=context)
    yield node
    node.destroy_node()


@pytest.fixture
def blobs(context):
    """Yield a blob node with default parameters."""
    node = BlobNode(context=context)
    yield node
    node.destroy_node()


def test_every_core_parameter_is_declared_by_exactly_one_node():
    declared = [spec.name for module in (flow_node, blob_node, speed_node)
                for spec in module.CORE_SPECS]
    assert sorted(declared) == sorted(PARAMS_BY_NAME)


def test_descriptors_carry_ranges_and_read_only(flow):
    alpha, levels, method, depth = flow.describe_parameters(
        ['flow.hs_pyramid.alpha', 'flow.hs_pyramid.levels', 'flow.method', 'qos.depth'])
    spec = PARAMS_BY_NAME['flow.hs_pyramid.alpha']
    assert alpha.floating_point_range[0].from_value == pytest.approx(spec.min)
    assert alpha.floating_point_range[0].to_value == pytest.approx(spec.max)
    assert alpha.description == spec.description and not alpha.read_only
    assert (levels.integer_range[0].from_value, levels.integer_range[0].to_value) == (1, 10)
    assert 'hs_pyramid' in method.additional_constraints
    assert depth.read_only


def test_array_descriptor_states_element_range():
    descriptor = parameter_descriptor(PARAMS_BY_NAME['blobs.roi'])
    assert not descriptor.floating_point_range
    assert '-100000' in descriptor.additional_constraints


def test_out_of_range_update_rejected_with_reason(flow):
    result = flow.set_parameters([Parameter('flow.hs_pyramid.alpha', value=100.0)])[0]
    assert not result.successful
    assert 'flow.hs_pyramid.alpha' in result.reason
    assert flow.get_parameter('flow.hs_pyramid.alpha').value == pytest.approx(0.04)


def test_read_only_update_rejected(flow):
    result = flow.set_parameters([Parameter('qos.depth', value=50)])[0]
    assert not result.successful and 'read-only' in result.reason
    assert flow.get_parameter('qos.depth').value == 5


def test_unknown_choice_rejected_by_core_validation(flow):
    step = flow.step
    result = flow.set_parameters([Parameter('flow.method', value='magic')])[0]
    assert not result.successful
    assert 'flow.method' in result.reason and 'magic' in result.reason
    assert flow.step is step


def test_contradicting_update_never_half_applied(blobs):
    step = blobs.step
    result = blobs.set_parameters_atomically([Parameter('blobs.min_area', value=500),
                                              Parameter('blobs.max_area', value=100)])
    assert not result.successful
    assert 'blobs.min_area' in result.reason
    assert blobs.get_parameter('blobs.min_area').value == 40
    assert blobs.get_parameter('blobs.max_area').value == 1_000_000
    assert blobs.step is step and blobs.step.min_area == 40


def test_odd_window_rule_rejected(blobs):
    result = blobs.set_parameters([Parameter('segmentation.median_size', value=4)])[0]
    assert not result.successful and 'segmentation.median_size' in result.reason


def test_valid_updates_rebuild_the_core_step(flow, blobs):
    assert flow.set_parameters([Parameter('flow.method', value='lk')])[0].successful
    assert flow.step.method == 'lk'
    assert blobs.set_parameters_atomically([Parameter('blobs.min_area', value=77),
                                            Parameter('blobs.roi', value=[0.0, 0.0, 50.0,
                                                                          0.0, 50.0, 50.0])]
                                           ).successful
    assert blobs.step.min_area == 77
    assert blobs.step.roi == (0.0, 0.0, 50.0, 0.0, 50.0, 50.0)


def test_roi_needs_three_points(blobs):
    result = blobs.set_parameters([Parameter('blobs.roi', value=[1.0, 2.0, 3.0, 4.0])])[0]
    assert not result.successful and 'blobs.roi' in result.reason


def test_bad_override_at_start_names_the_parameter(context):
    with pytest.raises(ValueError, match='flow.hs_pyramid.alpha'):
        FlowNode(context=context,
                 parameter_overrides=[Parameter('flow.hs_pyramid.alpha', value=100.0)])
    with pytest.raises(ValueError, match='qos.reliability'):
        BlobNode(context=context,
                 parameter_overrides=[Parameter('qos.reliability', value='sometimes')])


def test_missing_calibration_file_names_the_parameter(context, tmp_path):
    missing = tmp_path / 'nowhere.yaml'
    with pytest.raises(ValueError, match='calibration_path.*nowhere.yaml'):
        SpeedNode(context=context,
                  parameter_overrides=[Parameter('calibration_path', value=str(missing))])


def test_tracking_update_rebuilds_the_step(context):
    node = SpeedNode(context=context)
    try:
        step = node.step
        assert node.set_parameters([Parameter('tracking.gate', value=8.0)])[0].successful
        assert node.step is not step and node.step.tracker.gate == 8.0
    finally:
        node.destroy_node()


def test_qos_from_parameters():
    live = qos_from_values({'qos.reliability': 'best_effort', 'qos.depth': 5})
    assert live.reliability == qos_profile_sensor_data.reliability
    assert live.depth == 5
    replay = qos_from_values({'qos.reliability': 'reliable', 'qos.depth': 80})
    assert replay.reliability == ReliabilityPolicy.RELIABLE and replay.depth == 80


def test_help_lists_parameters_without_starting_ros(capsys):
    for module in (flow_node, blob_node, speed_node, pipeline):
        with pytest.raises(SystemExit) as exit_info:
            module.main([module.__name__, '--help'])
        assert exit_info.value.code == 0
        out = capsys.readouterr().out
        assert out.startswith('usage:')
        for spec in module.ALL_SPECS:
            assert spec.name in out
    assert not rclpy.ok()


def test_help_table_shows_default_range_and_read_only():
    text = format_parameters([PARAMS_BY_NAME['flow.hs_pyramid.levels'],
                              *speed_node.SPEED_NODE_SPECS[:1]])
    assert 'flow.hs_pyramid.levels (int, default 4, range [1, 10])' in text
    assert "calibration_path (str, default '', read-only)" in text


def test_bad_parameter_exits_1_with_one_line():
    proc = subprocess.run(
        ['python', '-m', 'vspeed_ros.ros.blob_node', '--ros-args', '-p',
         'blobs.min_area:=0'], capture_output=True, text=True, timeout=120,
        env=os.environ.copy())
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith('blob_node:')]
    assert len(lines) == 1 and 'blobs.min_area' in lines[0]


def _header(index: int) -> Header:
    """Return the header of frame ``index`` of a 25 frames/s camera."""
    header = Header(frame_id='camera')
    header.stamp.sec, header.stamp.nanosec = divmod(index * 40_000_000, 1_000_000_000)
    return header


@pytest.mark.parametrize('depth, lag, without', [(40, 82, 0), (5, 40, 10)])
def test_blob_node_keeps_the_frames_a_lagging_flow_needs(context, depth, lag, without):
    # Evidence mode pairs each flow with its image_raw frame by stamp. With
    # qos.depth 40 a flow may arrive 2 * 40 + 2 = 82 frames after its image
    # (a reliable replay on a loaded machine): every flow finds its frame. At
    # the default depth 5 the buffer is image_buffer = 30 frames, so of 40
    # images received before their flows the first 10 are gone.
    node = BlobNode(context=context, parameter_overrides=[Parameter('qos.depth', value=depth)])
    try:
        assert node.wants_images
        assert node.image_capacity == max(30, 2 * depth + 2)
        image = np.zeros((48, 64, 3), np.uint8)
        flow = np.zeros((48, 64, 2), np.float32)
        for index in range(lag):
            node.remember_image(image, _header(index))
        for index in range(lag):
            node.process_flow(flow, _header(index))
        assert node.flows_without_image == without
        assert not node._images
    finally:
        node.destroy_node()
