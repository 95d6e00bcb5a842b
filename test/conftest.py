"""
Shared pytest configuration: loopback-only DDS, a domain id per run, data paths.

The environment is set at import time, before any test module can import
rclpy, and every subprocess a test starts inherits it.
"""

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

# DDS never leaves this machine, and concurrent test runs never meet: a
# domain id of this process's own in 1..200 (232 is the largest valid id).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 200)
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(REPO_ROOT / 'config' / 'fastdds_profile.xml'))
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
# Plots are written to files only.
os.environ.setdefault('MPLBACKEND', 'Agg')


def _find_shared_data() -> Path | None:
    candidates = [os.environ.get('VSPEED_SHARED_DATA'),
                  REPO_ROOT.parent / 'shared' / 'data',
                  Path('/work/shared/data')]
    for candidate in candidates:
        if candidate and (Path(candidate) / 'README.md').is_file():
            return Path(candidate)
    return None


@pytest.fixture(scope='session')
def repo_root() -> Path:
    """Return the repository root."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def shared_data() -> Path:
    """Return the shared data directory (real clips, chessboards), or skip."""
    path = _find_shared_data()
    if path is None:
        pytest.skip('shared data (../shared/data) not found; set VSPEED_SHARED_DATA')
    return path
