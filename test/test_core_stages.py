"""The stages of vspeed_ros.core: one package each, imports only downward, nothing of ROS."""

import ast
from pathlib import Path
import re

CORE = Path(__file__).resolve().parents[1] / 'vspeed_ros' / 'core'
MAY_IMPORT = re.compile(r'^May import: (.*)\.$', re.M)
NOTHING = 'nothing else in core'
# ROS and the package's ROS side: none of it may be imported by the core.
FORBIDDEN = ('rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'sensor_msgs', 'std_msgs',
             'builtin_interfaces', 'visualization_msgs', 'diagnostic_msgs', 'geometry_msgs',
             'rosbags', 'rosbag2_py', 'launch', 'launch_ros', 'ament_index_python', 'cv_bridge',
             'vspeed_ros.ros', 'vspeed_ros.cli')


def _stages() -> dict[str, set[str]]:
    """Return each stage package with the stages its docstring says it may import."""
    stages = {}
    for init in sorted(CORE.glob('*/__init__.py')):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ''
        found = MAY_IMPORT.findall(doc)
        assert len(found) == 1, f'{init}: the docstring needs one "May import: ..." line'
        names = found[0]
        stages[init.parent.name] = (set() if names == NOTHING else
                                    {name.strip() for name in names.split(',')})
    return stages


def _imported(path: Path) -> set[str]:
    """Return every module (or module.name) a file imports, at any depth, made absolute."""
    rel = path.relative_to(CORE.parents[1]).with_suffix('')
    # The package a relative import starts from (for __init__.py: the package itself).
    package = '.'.join(rel.parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            out.add(module)
            out.update(f'{module}.{alias.name}' for alias in node.names)
    return out


def _stage_of(module: str) -> str | None:
    """Return the stage a module under vspeed_ros.core belongs to (None: not under it)."""
    parts = module.split('.')
    if parts[:2] != ['vspeed_ros', 'core'] or len(parts) < 3:
        return None
    return parts[2]


def _modules() -> list[Path]:
    """Return every Python file of the core."""
    return sorted(p for p in CORE.rglob('*.py') if '__pycache__' not in p.parts)


def test_core_is_stage_packages_only():
    loose = sorted(p.name for p in CORE.glob('*.py') if p.name != '__init__.py')
    assert not loose, f'modules loose in core/ (put each in the package of its stage): {loose}'
    stages = _stages()
    for path in _modules():
        folder = path.parent
        while folder != CORE:
            assert (folder / '__init__.py').is_file(), f'{folder} has no __init__.py'
            folder = folder.parent
        if path.parent != CORE:
            stage = path.relative_to(CORE).parts[0]
            assert stage in stages, f'{path}: {stage}/ is not a stage package'


def test_stages_are_listed_bottom_to_top_and_import_only_below():
    stages = _stages()
    doc = ast.get_docstring(ast.parse((CORE / '__init__.py').read_text())) or ''
    listed = re.findall(r'``(\w+)``', doc.partition('bottom to top')[2])
    assert sorted(listed) == sorted(stages), \
        f'core/__init__.py lists the stages {listed}; the packages are {sorted(stages)}'
    for i, stage in enumerate(listed):
        below = set(listed[:i])
        assert stages[stage] <= below, \
            f'{stage} may import {sorted(stages[stage] - below)}, which are not below it'


def test_each_module_imports_only_its_stage_and_the_stages_it_may():
    stages = _stages()
    wrong = {}
    for path in _modules():
        rel = path.relative_to(CORE)
        own = rel.parts[0] if len(rel.parts) > 1 else None
        allowed = stages.get(own, set()) | {own}
        for module in sorted(_imported(path)):
            target = _stage_of(module)
            if target is not None and target in stages and target not in allowed:
                wrong.setdefault((str(rel), target), module)
    lines = [f'{rel} imports {module} ({rel.split("/")[0]} may not import {target})'
             for (rel, target), module in sorted(wrong.items())]
    assert not lines, '\n'.join(lines)


def test_core_imports_nothing_of_ros_or_the_nodes_and_tools():
    wrong = []
    for path in _modules():
        for module in sorted(_imported(path)):
            if any(module == name or module.startswith(name + '.') for name in FORBIDDEN):
                wrong.append(f'{path.relative_to(CORE)} imports {module}')
    assert not wrong, '\n'.join(wrong)
