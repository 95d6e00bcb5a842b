"""Paths the lint tests check: everything that is ours, nothing of .venv or build."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
LINT_PATHS = [str(REPO_ROOT / name)
              for name in ('vspeed_ros', 'test', 'bench', 'launch_scripts', 'setup.py')
              if (REPO_ROOT / name).exists()]
