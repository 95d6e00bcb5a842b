"""
Structure of the launch files, read with ast (no launch package needed).

Running them under the launch system is test_launch_system.py's part; here,
everything the files name: executables, parameter files, included launch
files, argument descriptions, and the parameters they set.
"""

import ast
from pathlib import Path

from ament_index_python.packages import get_package_prefix
import pytest
from vspeed_ros.core.pipeline.params import load_params_yaml, PARAMS
from vspeed_ros.ros import blob_node, flow_node, intake_node, speed_node
import yaml

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'launch_scripts'
FILES = ('vspeed.launch.py', 'pipeline.launch.py', 'multi_camera.launch.py')
NODE_SPECS = {'intake_node': intake_node.ALL_SPECS, 'flow_node': flow_node.ALL_SPECS,
              'blob_node': blob_node.ALL_SPECS, 'speed_node': speed_node.ALL_SPECS}


def calls(tree: ast.AST, name: str) -> list[ast.Call]:
    """Return every call of ``name(...)`` in a tree."""
    return [node for node in ast.walk(tree) if isinstance(node, ast.Call) and
            getattr(node.func, 'id', getattr(node.func, 'attr', None)) == name]


def keyword(call: ast.Call, name: str) -> ast.AST | None:
    """Return a keyword argument's node."""
    return next((kw.value for kw in call.keywords if kw.arg == name), None)


def strings(node: ast.AST) -> set[str]:
    """Return every string constant under a node."""
    return {n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and
            isinstance(n.value, str)}


@pytest.fixture(params=FILES)
def launch_file(request) -> tuple[str, ast.Module]:
    """Return a launch file's name and parsed tree."""
    return request.param, ast.parse((LAUNCH / request.param).read_text())


def test_defines_generate_launch_description(launch_file):
    _, tree = launch_file
    names = {f.name for f in tree.body if isinstance(f, ast.FunctionDef)}
    assert 'generate_launch_description' in names


def test_every_argument_has_a_description(launch_file):
    _, tree = launch_file
    arguments = calls(tree, 'DeclareLaunchArgument')
    assert arguments
    for call in arguments:
        description = keyword(call, 'description')
        assert description is not None and strings(description), ast.unparse(call)


def test_named_executables_are_installed(launch_file):
    _, tree = launch_file
    lib = Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros'
    for call in calls(tree, 'Node'):
        assert ast.literal_eval(keyword(call, 'package')) == 'vspeed_ros'
        executable = keyword(call, 'executable')
        names = strings(executable) if isinstance(executable, ast.Constant) else set()
        if not names:  # a comprehension over NODES
            names = {exe for exe, _ in vspeed_nodes(tree)}
        for name in names:
            assert (lib / name).is_file(), name


def vspeed_nodes(tree: ast.Module) -> list[tuple[str, str]]:
    """Return the NODES table of vspeed.launch.py."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'NODES':
            return ast.literal_eval(node.value)
    return []


def test_parameter_files_and_includes_exist(launch_file):
    _, tree = launch_file
    for call in calls(tree, 'PathJoinSubstitution'):
        parts = [p for p in strings(call) if p not in ('config', 'launch')]
        for part in parts:
            if part.endswith('.yaml'):
                assert (REPO / 'config' / part).is_file(), part
            elif part.endswith('.launch.py'):
                assert (LAUNCH / part).is_file(), part


def test_separate_launch_names_the_four_nodes():
    tree = ast.parse((LAUNCH / 'vspeed.launch.py').read_text())
    assert list(vspeed_nodes(tree)) == [(n, n) for n in NODE_SPECS]
    assert {'namespace', 'source', 'calibration', 'params_file', 'use_sim_time'} <= \
        declared_arguments('vspeed.launch.py')


def dicts(tree: ast.Module) -> list[dict]:
    """Return every dict display of a tree as {key: value node}, string keys only."""
    return [{k.value: v for k, v in zip(n.keys, n.values) if isinstance(k, ast.Constant)}
            for n in ast.walk(tree) if isinstance(n, ast.Dict)]


def declared_arguments(name: str) -> set[str]:
    """Return the launch arguments a file declares."""
    tree = ast.parse((LAUNCH / name).read_text())
    return {ast.literal_eval(c.args[0]) for c in calls(tree, 'DeclareLaunchArgument')}


def test_parameters_set_by_launch_files_are_declared_by_their_nodes():
    every = {spec.name for specs in NODE_SPECS.values() for spec in specs} | {'use_sim_time'}
    tree = ast.parse((LAUNCH / 'vspeed.launch.py').read_text())
    per_node = [table for table in dicts(tree) if set(table) <= set(NODE_SPECS)]
    assert per_node
    for table in per_node:
        for node, params in table.items():
            names = {spec.name for spec in NODE_SPECS[node]}
            assert {key.value for key in params.keys} <= names, node
    assert all(set(table) <= every | set(NODE_SPECS) for table in dicts(tree))
    tree = ast.parse((LAUNCH / 'pipeline.launch.py').read_text())
    assert all(set(table) <= every for table in dicts(tree))


def test_multi_camera_passes_only_arguments_vspeed_launch_declares():
    tree = ast.parse((LAUNCH / 'multi_camera.launch.py').read_text())
    passed = set().union(*(set(table) for table in dicts(tree)))
    assert passed and passed <= declared_arguments('vspeed.launch.py')


def test_multi_camera_includes_one_namespace_per_camera():
    tree = ast.parse((LAUNCH / 'multi_camera.launch.py').read_text())
    cameras = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                   and getattr(n.targets[0], 'id', '') == 'CAMERAS')
    assert len(cameras) >= 2 and len(set(cameras)) == len(cameras)
    assert calls(tree, 'IncludeLaunchDescription')
    assert 'vspeed.launch.py' in strings(tree)


def flatten(tree: dict, prefix: str = '') -> dict:
    """Return nested parameters as dotted names."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_config_holds_every_default_of_every_node():
    document = yaml.safe_load((REPO / 'config' / 'vspeed.yaml').read_text())
    shared = flatten(document['/**']['ros__parameters'])
    for node, specs in NODE_SPECS.items():
        own = flatten(document[f'/**/{node}']['ros__parameters'])
        assert not set(own) & set(shared), node
        values = {**shared, **own}
        for spec in specs:
            assert spec.name in values, f'{node}: {spec.name}'
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            assert values[spec.name] == default, spec.name
            assert type(values[spec.name]) is type(default), spec.name
    defaults = {spec.name: spec.default for spec in PARAMS}
    assert load_params_yaml(REPO / 'config' / 'vspeed.yaml') == defaults


def test_hd_profile_overrides_known_parameters_with_valid_values():
    document = yaml.safe_load((REPO / 'config' / 'vspeed_hd.yaml').read_text())
    values = flatten(document['/**']['ros__parameters'])
    specs = {spec.name: spec for node_specs in NODE_SPECS.values() for spec in node_specs}
    assert values == {'qos.depth': 5}
    for name, value in values.items():
        spec = specs[name]
        assert type(value) is type(spec.default) and spec.min <= value <= spec.max, name
    # The core's parameters (qos is the nodes' own): all defaults.
    core = load_params_yaml(REPO / 'config' / 'vspeed_hd.yaml')
    assert core == {spec.name: spec.default for spec in PARAMS}


def test_seed_profile_sets_only_the_seed_mode_and_its_confirmation():
    values = load_params_yaml(REPO / 'config' / 'vspeed_seed.yaml')
    defaults = {spec.name: spec.default for spec in PARAMS}
    assert {name: value for name, value in values.items() if value != defaults[name]} == \
        {'segmentation.mode': 'seed', 'tracking.confirm_whole': False,
         'tracking.confirm_travel': 0.0}
