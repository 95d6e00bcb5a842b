"""
Shared pytest configuration: loopback-only DDS, a domain id per run, data paths.

The environment is set at import time, before any test module can import
rclpy, and every subprocess a test starts inherits it.
"""

import itertools
import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

# DDS never leaves this machine, and concurrent test runs never meet: a
# domain id of this process's own (and, below, one per module and per test).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
_DOMAIN_BASE = os.getpid() % 229
_DOMAINS = itertools.count()


def _next_domain() -> str:
    # 1..229, a new one on every call: 232 is the largest valid id.
    return str(1 + (_DOMAIN_BASE + next(_DOMAINS)) % 229)


os.environ['ROS_DOMAIN_ID'] = _next_domain()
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


@pytest.fixture(scope='module', autouse=True)
def _domain_per_module():
    """Give each test module (and its module-scoped fixtures) a domain id of its own."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', _next_domain())
        yield


@pytest.fixture(autouse=True)
def _domain_per_test(monkeypatch):
    """
    Give each test a domain id of its own.

    Participants a finished test leaves in this process (contexts of
    in-process nodes) and processes it started can then never meet the next
    test's nodes, nor slow its discovery.
    """
    monkeypatch.setenv('ROS_DOMAIN_ID', _next_domain())
