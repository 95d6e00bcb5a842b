"""The one parameter schema: defaults, validation, the ROS parameter-file layout."""

import pytest

from vspeed_ros.core.flow.estimator import method_options
from vspeed_ros.core.pipeline.frame_pipeline import MotionPipeline
from vspeed_ros.core.pipeline.params import (default_params, group_options, GROUPS,
                                             load_params_yaml, PARAMS, PARAMS_BY_NAME,
                                             validate_params)


def test_every_parameter_is_grouped_described_and_valid_by_default():
    assert {spec.group for spec in PARAMS} == set(GROUPS)
    assert len(PARAMS_BY_NAME) == len(PARAMS)
    for spec in PARAMS:
        assert spec.description and spec.kind in ('bool', 'int', 'float', 'str',
                                                  'float_array')
        if spec.choices:
            assert spec.default in spec.choices
    assert validate_params({}) == default_params()


def test_flow_options_are_the_flow_methods_own():
    values = default_params()
    assert group_options(values, 'flow.hs') == method_options('hs')
    assert group_options(values, 'flow.lk_pyramid') == method_options('lk_pyramid')


def test_conversion_and_base():
    base = validate_params({'tracking.gate': 3})
    assert base['tracking.gate'] == 3.0 and isinstance(base['tracking.gate'], float)
    update = validate_params({'blobs.roi': [0, 0, 100, 0, 100, 50]}, base=base)
    assert update['blobs.roi'] == (0.0, 0.0, 100.0, 0.0, 100.0, 50.0)
    assert update['tracking.gate'] == 3.0


@pytest.mark.parametrize('values, message', [
    ({'flow.method': 'magic'}, 'flow.method'),
    ({'flow.hs.alpha': -1.0}, 'flow.hs.alpha'),
    ({'flow.lk.window': 4}, 'odd'),
    ({'tracking.min_hits': 2.5}, 'tracking.min_hits: expected an integer'),
    ({'tracking.min_hits': True}, 'tracking.min_hits'),
    ({'tracking.gate': float('nan')}, 'tracking.gate'),
    ({'tracking.max_coast_s': 'long'}, 'tracking.max_coast_s: expected a number'),
    ({'speed.method': 'guess'}, 'speed.method'),
    ({'segmentation.median_size': 4}, 'segmentation.median_size: must be odd'),
    ({'blobs.min_area': 500, 'blobs.max_area': 100}, 'blobs.min_area'),
    ({'blobs.roi': [1, 2, 3, 4]}, 'blobs.roi'),
    ({'tracking.speed_limit': 3}, 'tracking.speed_limit: unknown'),
])
def test_invalid_values_are_refused_whole(values, message):
    base = default_params()
    snapshot = dict(base)
    with pytest.raises(ValueError, match=message):
        validate_params(dict({'tracking.min_iou': 0.5}, **values), base=base)
    assert base == snapshot


def test_ros_parameter_file(tmp_path):
    path = tmp_path / 'vspeed.yaml'
    path.write_text(
        '/**:\n'
        '  ros__parameters:\n'
        '    use_sim_time: false\n'
        '    flow:\n'
        '      method: hs\n'
        '      hs: {alpha: 0.05}\n'
        '    tracking.min_hits: 4\n'
        'speed_node:\n'
        '  ros__parameters:\n'
        '    speed: {method: path}\n')
    values = load_params_yaml(path)
    assert values['flow.method'] == 'hs' and values['flow.hs.alpha'] == 0.05
    assert values['tracking.min_hits'] == 4 and values['speed.method'] == 'path'
    assert values['blobs.min_area'] == default_params()['blobs.min_area']
    pipeline = MotionPipeline(values)
    assert pipeline.flow.estimator.options['alpha'] == 0.05
    assert pipeline.tracking.tracker.min_hits == 4


@pytest.mark.parametrize('text, message', [
    ('a: [1, 2', 'not valid YAML'),
    ('- 1\n- 2\n', 'not a ROS parameter file'),
    ('node: {x: 1}\n', 'no ros__parameters'),
    ('node:\n  ros__parameters:\n    tracking: {gate: -3}\n', 'tracking.gate'),
])
def test_bad_parameter_files(tmp_path, text, message):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        load_params_yaml(path)
    assert str(path) in str(info.value)


def test_missing_parameter_file(tmp_path):
    with pytest.raises(ValueError, match='cannot read'):
        load_params_yaml(tmp_path / 'none.yaml')
