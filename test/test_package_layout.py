"""The installed layout that `ros2 run` and `ros2 launch` rely on."""

import ast
import os
from pathlib import Path
import subprocess
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _console_scripts() -> list[str]:
    """Read the console entry point names from setup.py without running it."""
    tree = ast.parse((REPO_ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'CONSOLE_SCRIPTS' for t in node.targets):
            return [ast.literal_eval(elt).split('=')[0].strip() for elt in node.value.elts]
    raise AssertionError('setup.py has no CONSOLE_SCRIPTS list')


SCRIPTS = _console_scripts()


def test_ament_index_finds_package():
    prefix = Path(get_package_prefix('vspeed_ros'))
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'vspeed_ros').is_file()
    share = Path(get_package_share_directory('vspeed_ros'))
    assert (share / 'package.xml').is_file()


def test_package_xml_declares_dependencies():
    root = ET.parse(REPO_ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    declared = {el.text for el in root if el.tag.endswith('depend')}
    for key in ('rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'visualization_msgs',
                'diagnostic_msgs', 'python3-opencv', 'python3-numpy', 'python3-scipy',
                'python3-matplotlib', 'python3-yaml', 'ament_flake8', 'ament_pep257'):
        assert key in declared, key
    assert root.find('export/build_type').text == 'ament_python'


def test_share_holds_config_and_launch():
    share = Path(get_package_share_directory('vspeed_ros'))
    assert (share / 'config' / 'fastdds_profile.xml').is_file()
    for launch_file in (REPO_ROOT / 'launch_scripts').glob('*.launch.py'):
        assert (share / 'launch' / launch_file.name).is_file(), launch_file.name


@pytest.mark.parametrize('name', SCRIPTS)
def test_entry_point_is_installed_and_answers_help(name):
    exe = Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros' / name
    assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} is not an executable'
    proc = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=120,
                          env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'usage' in proc.stdout.lower(), proc.stdout[:500]
    assert 'Traceback' not in proc.stderr
