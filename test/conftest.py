"""
Shared pytest configuration: loopback-only DDS, a domain id per run, data paths.

The environment is set at import time, before any test module can import
rclpy, and every subprocess a test starts inherits it.
"""

import fcntl
import itertools
import os
from pathlib import Path
import tempfile

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

# DDS never leaves this machine, and concurrent test runs never meet: each
# pytest process claims a block of domain ids of its own (an exclusive lock on
# a file per block, released when the process ends) and hands out a new id
# of that block to each module and each test.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
_BLOCKS = 4
_BLOCK_SIZE = 229 // _BLOCKS
_LOCK_DIR = Path(tempfile.gettempdir()) / 'vspeed_ros_test_domains'
_block_lock = None


def _claim_block() -> int:
    """Return the index of a block of domain ids no other test run holds."""
    global _block_lock
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % _BLOCKS
    for offset in range(_BLOCKS):
        block = (start + offset) % _BLOCKS
        handle = open(_LOCK_DIR / f'block{block}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _block_lock = handle  # held open, so locked, until this process exits
        return block
    # More concurrent runs than blocks: share one, as before the locks.
    return start


_DOMAIN_BASE = 1 + _claim_block() * _BLOCK_SIZE
_DOMAINS = itertools.count()


def _next_domain() -> str:
    # A new id of this run's block on every call (1..229; 232 is the largest).
    return str(_DOMAIN_BASE + next(_DOMAINS) % _BLOCK_SIZE)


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
