"""
Fault injection, parameters and paths: bad values refused with a reason, outputs protected.

Out-of-range and wrong-type parameters are refused (at start and at run
time) with a reason naming the parameter and nothing applied; report paths
refuse to replace files they did not create unless told to; reports are
written through a temporary file and a rename, so a failed write leaves the
old file whole; YAML is only read with a safe loader.
"""

import json
import os
from pathlib import Path
import re

import pytest
import rclpy
from rclpy.parameter import Parameter

from vspeed_ros.cli import estimate
from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.output import output_files
from vspeed_ros.core.output import report as report_module
from vspeed_ros.core.pipeline.params import load_params_yaml
from vspeed_ros.ros.flow_node import FlowNode
from vspeed_ros.ros.speed_node import SpeedNode

PACKAGE = Path(__file__).resolve().parents[1] / 'vspeed_ros'


@pytest.fixture
def context():
    """Yield a private, initialised rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('name,value', [
    ('flow.hs_pyramid.alpha', -1.0),        # below its range
    ('flow.hs_pyramid.levels', 1000),       # above its range
    ('flow.hs_pyramid.alpha', 'big'),       # wrong type
    ('flow.method', 'magic'),               # not a choice
])
def test_bad_run_time_update_refused_with_reason(context, name, value):
    node = FlowNode(context=context)
    try:
        before = node.get_parameter(name).value
        step = node.step
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and result.reason
        assert node.get_parameter(name).value == before and node.step is step
    finally:
        node.destroy_node()


def test_bad_start_value_refused_naming_the_parameter(context):
    with pytest.raises(ValueError, match='flow.hs_pyramid.alpha'):
        FlowNode(context=context, parameter_overrides=[
            Parameter('flow.hs_pyramid.alpha', value=-5.0)])


def test_speed_node_refuses_to_replace_a_report_it_did_not_write(context, tmp_path):
    report = tmp_path / 'report.json'
    report.write_text('{"precious": true}\n')
    with pytest.raises(ValueError, match='report.overwrite'):
        SpeedNode(context=context, parameter_overrides=[
            Parameter('report.path', value=str(report))])
    assert report.read_text() == '{"precious": true}\n'
    node = SpeedNode(context=context, parameter_overrides=[
        Parameter('report.path', value=str(report)), Parameter('report.overwrite', value=True)])
    try:
        node.write_report()
        assert json.loads(report.read_text())['vehicles'] == []
    finally:
        node.destroy_node()


@pytest.mark.parametrize('where', ['under_a_file', 'proc', 'a_folder'])
def test_speed_node_refuses_a_report_path_it_cannot_write(context, tmp_path, where):
    (tmp_path / 'file').write_text('a file')
    (tmp_path / 'folder').mkdir()
    report = {'under_a_file': tmp_path / 'file' / 'report.json',
              'proc': Path('/proc/vspeed/report.json'), 'a_folder': tmp_path / 'folder'}[where]
    with pytest.raises(ValueError, match=f'{report}: .*parameter report.path'):
        SpeedNode(context=context, parameter_overrides=[
            Parameter('report.path', value=str(report))])


def test_speed_node_refuses_rotated_parts_of_an_earlier_run(context, tmp_path):
    part = tmp_path / 'report-0001.json'
    part.write_text('{"earlier": true}\n')
    with pytest.raises(ValueError, match='report-0001.json exists'):
        SpeedNode(context=context, parameter_overrides=[
            Parameter('report.path', value=str(tmp_path / 'report.json'))])
    assert part.read_text() == '{"earlier": true}\n'


def test_estimate_refuses_existing_outputs_without_force(tmp_path, capsys):
    report = tmp_path / 'report.json'
    report.write_text('keep me')
    status = estimate.main([str(tmp_path / 'missing.avi'), '--report', str(report)])
    assert status != 0 and report.read_text() == 'keep me'
    assert 'exists' in capsys.readouterr().err


def test_report_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / 'report.json'
    path.write_text('old report')
    good = {'source': 's', 'vehicles': []}

    def crash(src: str, dst: str) -> None:
        raise OSError('disk gone')

    # The atomic write lives in core/output/output_files.py (os.replace there).
    monkeypatch.setattr(output_files.os, 'replace', crash)
    with pytest.raises(OSError):
        report_module.write_report_json(path, good, overwrite=True)
    # A report that cannot be serialised (NaN) never half-replaces the old one either.
    monkeypatch.undo()
    with pytest.raises(ValueError):
        report_module.write_report_json(path, {'x': float('nan')}, overwrite=True)
    assert path.read_text() == 'old report'
    assert sorted(os.listdir(tmp_path)) == ['report.json'], 'a temporary file was left'


def test_yaml_inputs_use_a_safe_loader(tmp_path):
    marker = tmp_path / 'pwned'
    evil = f'!!python/object/apply:os.system ["touch {marker}"]\n'
    for loader in (load_calibration, load_params_yaml):
        path = tmp_path / f'{loader.__name__}.yaml'
        path.write_text(evil)
        with pytest.raises(ValueError, match=path.name):
            loader(path)
    assert not marker.exists()


def test_no_unsafe_yaml_loader_in_the_package():
    unsafe = re.compile(r'yaml\.(load|unsafe_load|full_load)\(|Loader=yaml\.(Loader|FullLoader|'
                        r'UnsafeLoader)')
    offenders = [str(p) for p in PACKAGE.rglob('*.py') if unsafe.search(p.read_text())]
    assert offenders == []
