"""vspeed_ros.core imports and computes in a Python where rclpy cannot be imported."""

import os
from pathlib import Path
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parents[1]

# Every ROS Python package is made unimportable (a None entry in sys.modules
# makes `import x` raise ImportError), then every core module is imported and
# a small computation with a known answer is run.
SCRIPT = r"""
import importlib, pkgutil, sys
for name in ('rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'std_msgs', 'builtin_interfaces',
             'visualization_msgs', 'diagnostic_msgs', 'geometry_msgs', 'rosbags'):
    sys.modules[name] = None
try:
    import rclpy  # noqa: F401
except ImportError:
    pass
else:
    raise SystemExit('rclpy was importable')
import numpy as np
import vspeed_ros.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, 'vspeed_ros.core.')]
for name in names:
    importlib.import_module(name)
from vspeed_ros.core.camera.camera import CameraModel
K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
cam = CameraModel.looking_at([0.0, -10.0, 8.0], [0.0, 10.0, 0.0], K, 640, 480)
u, v = cam.road_to_image(np.array([1.0, -2.0]), np.array([5.0, 12.0]))
x, y = cam.image_to_road(u, v)
assert np.allclose(x, [1.0, -2.0], atol=1e-6) and np.allclose(y, [5.0, 12.0], atol=1e-6)
print('core modules:', len(names))
"""


def test_core_imports_and_works_without_rclpy():
    env = os.environ.copy()
    env['PYTHONPATH'] = str(REPO_ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    proc = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'core modules:' in proc.stdout
