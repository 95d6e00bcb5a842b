"""
Soak: the node graph on a looping synthetic scene, memory and throughput sampled over time.

Runs intake_node (looping the 160x120 two-box scene of test/nodes_synthetic
at 25 frames/s), flow_node, blob_node and speed_node as separate processes,
on loopback DDS, for ``--duration`` seconds (default 600). Every
``--sample`` seconds it records each process's resident memory
(``/proc/PID/status`` VmRSS) and the frame counters the nodes publish on
``/diagnostics``. Prints a table and, with ``--json``, writes the samples and
the summary: RSS growth of each process after ``--warmup`` seconds, the lag
(frames published by intake minus frames tracked by speed_node) at warm-up
and at the end, and frames/s per window.

    python bench/soak.py --duration 600 --json soak.json
"""

import argparse
import importlib
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from ament_index_python.packages import get_package_prefix
from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor

# The scene lives with the tests.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
nodes_synthetic = importlib.import_module('nodes_synthetic')

NODES = ('intake_node', 'flow_node', 'blob_node', 'speed_node')
# /diagnostics key holding each node's frame count.
FRAME_KEYS = {'intake_node': 'frames_published', 'flow_node': 'frames',
              'blob_node': 'frames', 'speed_node': 'frames'}


def rss_mb(pid: int) -> float:
    """
    Return the resident memory of a process in MiB.

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    float
        VmRSS, or NaN when the process is gone.

    """
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def run(duration: float, sample: float, warmup: float, folder: Path) -> dict:
    """
    Run the graph and sample it.

    Parameters
    ----------
    duration : float
        Seconds to run.
    sample : float
        Seconds between samples.
    warmup : float
        Seconds before the reference sample of memory and lag.
    folder : pathlib.Path
        Scratch folder (frames, report).

    Returns
    -------
    dict
        ``samples`` (time, rss per node, frames per node) and ``summary``.

    """
    frames = nodes_synthetic.write_frames(folder / 'frames')
    lib = Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros'
    args = {
        'intake_node': ['-p', f'source:={frames}', '-p', 'loop:=true',
                        '-p', f'fps:={nodes_synthetic.FPS}', '-p', 'qos.reliability:=reliable',
                        '-p', 'qos.depth:=20'],
        'flow_node': ['-p', 'qos.reliability:=reliable', '-p', 'qos.depth:=20'],
        'blob_node': ['-p', 'qos.reliability:=reliable', '-p', 'qos.depth:=20'],
        'speed_node': ['-p', 'qos.reliability:=reliable', '-p', 'qos.depth:=20',
                       '-p', f'report.path:={folder / "report.json"}'],
    }
    # Logs go to files: a pipe nobody reads fills up and blocks the node's logging.
    logs = {name: open(folder / f'{name}.log', 'w') for name in NODES}
    procs = {name: subprocess.Popen([str(lib / name), '--ros-args', *args[name]],
                                    stdout=subprocess.DEVNULL, stderr=logs[name])
             for name in NODES}
    rclpy.init()
    node = rclpy.create_node('soak_monitor')
    counts = dict.fromkeys(NODES, 0)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            name = status.name.rsplit('/', 1)[-1]
            if name in counts:
                values = {kv.key: kv.value for kv in status.values}
                counts[name] = int(values.get(FRAME_KEYS[name], counts[name]))

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    samples = []
    start = time.monotonic()
    try:
        while time.monotonic() - start < duration:
            next_at = time.monotonic() + sample
            while time.monotonic() < next_at:
                executor.spin_once(timeout_sec=0.1)
            samples.append({'t': round(time.monotonic() - start, 2),
                            'rss_mb': {n: round(rss_mb(p.pid), 2) for n, p in procs.items()},
                            'frames': dict(counts),
                            'alive': {n: p.poll() is None for n, p in procs.items()}})
            print(f'soak: t={samples[-1]["t"]:.0f} s rss={samples[-1]["rss_mb"]} '
                  f'frames={counts}', file=sys.stderr, flush=True)
    finally:
        for proc in procs.values():
            proc.send_signal(signal.SIGINT)
        status = {}
        for name, proc in procs.items():
            try:
                status[name] = proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                status[name] = proc.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        for log in logs.values():
            log.close()
        for name, code in status.items():
            if code != 0:
                # The log lives in the temporary folder: show why before it goes.
                tail = (folder / f'{name}.log').read_text(errors='replace')[-3000:]
                print(f'soak: {name} exited {code}; end of its log:\n{tail}', file=sys.stderr)
    return {'samples': samples, 'exit_status': status, 'summary': summarize(samples, warmup)}


def summarize(samples: list[dict], warmup: float) -> dict:
    """
    Summarise samples: RSS growth after warm-up, lag, frames/s per window.

    Parameters
    ----------
    samples : list of dict
        As :func:`run` collects them.
    warmup : float
        Seconds of warm-up.

    Returns
    -------
    dict
        ``rss_growth_mb`` per node, ``lag_frames`` at warm-up and end,
        ``fps_windows`` (speed_node frames/s between samples after warm-up).

    """
    after = [s for s in samples if s['t'] >= warmup] or samples[-1:]
    first, last = after[0], samples[-1]
    growth = {n: round(max(s['rss_mb'][n] for s in after) - first['rss_mb'][n], 2)
              for n in NODES}

    def lag(s: dict) -> int:
        return s['frames']['intake_node'] - s['frames']['speed_node']

    fps = [round((b['frames']['speed_node'] - a['frames']['speed_node']) / (b['t'] - a['t']), 2)
           for a, b in zip(after, after[1:])]
    return {'rss_growth_mb': growth, 'rss_end_mb': last['rss_mb'],
            'lag_frames': {'warmup': lag(first), 'end': lag(last)}, 'fps_windows': fps,
            'frames': last['frames']}


def main(argv: list[str] | None = None) -> int:
    """
    Run the soak benchmark.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when every node lived to the end, 1 otherwise.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='seconds (600)')
    parser.add_argument('--sample', type=float, default=5.0, help='seconds between samples')
    parser.add_argument('--warmup', type=float, default=20.0, help='warm-up seconds (20)')
    parser.add_argument('--json', help='write samples and summary here')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with tempfile.TemporaryDirectory() as folder:
        result = run(args.duration, args.sample, args.warmup, Path(folder))
    summary = result['summary']
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + '\n')
    alive = all(result['samples'][-1]['alive'].values()) if result['samples'] else False
    return 0 if alive else 1


if __name__ == '__main__':
    sys.exit(main())
