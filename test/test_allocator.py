"""Tests of ``core.intake.allocator``: freed frame-sized arrays are reused, not faulted again."""

import os
import platform
import subprocess
import sys

import pytest

from vspeed_ros.core.intake.allocator import (environment_sets_policy, ENVIRONMENT_SETTINGS,
                                              keep_freed_memory, OPT_OUT, TUNABLES)

glibc_only = pytest.mark.skipif(platform.libc_ver()[0] != 'glibc',
                                reason='the policy is set through glibc mallopt')

# One process per policy: the allocator's settings cannot be undone. Each
# round allocates and fills five 1280x720 float32 arrays (the Horn-Schunck
# coefficients and scratch flow of one HD level), then frees them; the
# output is the minor page faults of the last rounds, per round.
_FAULTS_SCRIPT = """
import resource, sys
import numpy as np
from vspeed_ros.core.intake.allocator import keep_freed_memory
if sys.argv[1] == 'keep':
    assert keep_freed_memory()

def round_():
    arrays = [np.empty((720, 1280), np.float32) for _ in range(5)]
    for array in arrays:
        array.fill(1.0)

for _ in range(3):
    round_()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    round_()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10)
"""

#: 4 KiB pages in the five arrays of a round.
PAGES_PER_ROUND = 5 * 720 * 1280 * 4 // 4096


def faults_per_round(policy: str) -> float:
    """Return the page faults per round of the script under a policy."""
    env = {k: v for k, v in os.environ.items()
           if k not in ENVIRONMENT_SETTINGS + (TUNABLES, OPT_OUT)}
    result = subprocess.run([sys.executable, '-c', _FAULTS_SCRIPT, policy], env=env,
                            capture_output=True, text=True, timeout=120, check=True)
    return float(result.stdout.strip())


@glibc_only
def test_kept_memory_is_reused_without_page_faults():
    # Under glibc's default policy the freed arrays go back to the kernel and
    # every page faults in again (the control); kept, none does.
    assert faults_per_round('default') > PAGES_PER_ROUND / 2
    assert faults_per_round('keep') < PAGES_PER_ROUND / 100


@pytest.mark.parametrize('name', ENVIRONMENT_SETTINGS)
def test_glibc_settings_in_the_environment_take_precedence(monkeypatch, name):
    monkeypatch.setenv(name, '131072')
    assert keep_freed_memory() is False


@pytest.mark.parametrize('environ, chooses', [
    ({}, False),
    ({TUNABLES: 'glibc.cpu.hwcaps=-AVX2'}, False),
    ({TUNABLES: 'glibc.cpu.hwcaps=-AVX2:glibc.malloc.trim_threshold=0'}, True),
    ({OPT_OUT: 'system'}, True),
    ({OPT_OUT: 'keep'}, False),
])
def test_which_environments_choose_the_policy(environ, chooses):
    assert environment_sets_policy(environ) is chooses


def test_an_unknown_opt_out_value_is_named_and_memory_kept(monkeypatch, capsys):
    monkeypatch.setenv(OPT_OUT, 'sytem')
    for name in ENVIRONMENT_SETTINGS + (TUNABLES,):
        monkeypatch.delenv(name, raising=False)
    kept = keep_freed_memory()
    assert f"{OPT_OUT}='sytem': expected 'keep' or 'system'" in capsys.readouterr().err
    assert kept is (platform.libc_ver()[0] == 'glibc')
