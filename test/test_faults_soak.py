"""
Fault injection, soak (CI version): the node graph for 60 s on a looping scene.

Runs ``bench/soak.py --duration 60`` (the 10-minute soak is the same script
with its default duration). Every process must stay alive and exit 0 on
SIGINT, its resident memory must stay within 20 MB of its level after
warm-up, the lag between frames published and frames tracked must not grow
(no queue builds up), and every window must process frames. Marked ``slow``:
deselect with ``-m 'not slow'``.
"""

import json
from pathlib import Path
import subprocess
import sys

import pytest

SOAK = Path(__file__).resolve().parents[1] / 'bench' / 'soak.py'
MAX_GROWTH_MB = 20.0
# Frames the lag may differ by between warm-up and the end (queues are depth 20).
MAX_LAG_GROWTH = 60


@pytest.mark.slow
def test_soak_60_s_memory_flat_and_no_queue_growth(tmp_path):
    out = tmp_path / 'soak.json'
    result = subprocess.run([sys.executable, str(SOAK), '--duration', '60', '--sample', '5',
                             '--warmup', '20', '--json', str(out)],
                            capture_output=True, text=True, timeout=150)
    assert result.returncode == 0, result.stderr[-3000:]
    document = json.loads(out.read_text())
    summary = document['summary']
    assert document['exit_status'] == dict.fromkeys(document['exit_status'], 0), \
        result.stderr[-3000:]
    assert all(g <= MAX_GROWTH_MB for g in summary['rss_growth_mb'].values()), summary
    assert summary['lag_frames']['end'] - summary['lag_frames']['warmup'] <= MAX_LAG_GROWTH
    assert summary['fps_windows'] and all(f > 0 for f in summary['fps_windows']), summary
