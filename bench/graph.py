"""
Benchmark of the ROS graph: frames/s, end-to-end latency and CPU per node.

    python bench/graph.py [--seconds 10] [--sizes 640x480@30,1280x720@25]
                          [--modes separate,pipeline] [--flow-method hs_pyramid]
                          [--param NAME=VALUE ...]

For each size and mode, this process publishes synthetic camera frames (two
textured boxes crossing a textured road, bgr8) on ``camera/image`` at the
camera rate with reliable QoS, stamped with the system clock at publication.
``intake_node`` republishes them (``source: topic:camera/image``, stamps
kept), and the graph runs either as four processes (``separate``) or as one
``pipeline`` process (speed_node numbering the frames on ``camera_info``,
as vspeed.launch.py runs it). The latency of a frame is the time its ``vehicles``
message is received here minus its stamp; frames whose ``vehicles`` never
arrive are lost. CPU per process is read from ``/proc/<pid>/stat``
(``utime + stime``) over the measured span; 100 % is one core. ``CPU
ms/frame`` is the CPU of all processes over the frames delivered (two cores
hold at most ``2000 / fps`` ms of it: 80 ms at 25 fps); ``load`` is the
machine's 1-minute load average at the end of the span (other jobs).

Not a test: numbers depend on the machine. Targets (issue 7): keep up with
the camera with no frame lost on reliable QoS; p50 latency <= 50 ms at
640x480 in separate processes and <= 30 ms in ``pipeline``.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix
import cv2
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from vspeed_ros.ros.codec import numpy_to_image

NODES = ('intake_node', 'flow_node', 'blob_node', 'speed_node')
#: Parameters of one node only, as vspeed.launch.py sets them.
NODE_PARAMS = {'speed_node': ('-p', 'frame_index.topic:=camera_info')}
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def executable(name: str) -> str:
    """
    Return the installed path of a vspeed_ros executable.

    Parameters
    ----------
    name : str
        Entry point name.

    Returns
    -------
    str
        ``<prefix>/lib/vspeed_ros/<name>``.

    """
    return str(Path(get_package_prefix('vspeed_ros')) / 'lib' / 'vspeed_ros' / name)


def synthetic_frames(width: int, height: int, count: int) -> list[np.ndarray]:
    """
    Render frames of two textured boxes crossing a textured background.

    Parameters
    ----------
    width, height : int
        Frame size.
    count : int
        Number of distinct frames (the sequence is replayed in a loop).

    Returns
    -------
    list of numpy.ndarray
        ``(height, width, 3)`` uint8 BGR frames.

    """
    rng = np.random.default_rng(3)
    background = cv2.GaussianBlur((rng.random((height, width, 3)) * 255).astype(np.uint8),
                                  (0, 0), 2.0)
    box_h, box_w = height // 6, width // 6
    texture = cv2.GaussianBlur((rng.random((box_h, box_w, 3)) * 255).astype(np.uint8),
                               (0, 0), 1.5)
    step = max(1, (width - box_w) // count)
    images = []
    for k in range(count):
        image = background.copy()
        x = (k * step) % (width - box_w)
        image[height // 4:height // 4 + box_h, x:x + box_w] = texture
        x2 = width - box_w - x
        image[height // 2:height // 2 + box_h, x2:x2 + box_w] = texture
        images.append(image)
    return images


def cpu_seconds(pid: int) -> float:
    """
    Return the CPU time (user + system) a process has used.

    Parameters
    ----------
    pid : int
        Process id.

    Returns
    -------
    float
        Seconds, or NaN if the process is gone.

    """
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    # Fields after the command name: utime and stime are the 12th and 13th.
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def start_graph(mode: str, flow_method: str, depth: int = 30,
                params: tuple[str, ...] = ()) -> dict[str, subprocess.Popen]:
    """
    Start the graph's processes.

    Parameters
    ----------
    mode : str
        ``'separate'`` or ``'pipeline'``.
    flow_method : str
        ``flow.method`` of flow_node.
    depth : int
        ``qos.depth`` of every node.
    params : tuple of str
        More ``NAME=VALUE`` parameters given to every node (``-p NAME:=VALUE``).

    Returns
    -------
    dict
        Process name -> process.

    """
    common = ['--ros-args', '-p', 'qos.reliability:=reliable', '-p', f'qos.depth:={depth}',
              '-p', 'source:=topic:camera/image', '-p', f'flow.method:={flow_method}',
              '--log-level', 'warn']
    for param in params:
        name, value = param.split('=', 1)
        common[-2:-2] = ['-p', f'{name}:={value}']
    names = NODES if mode == 'separate' else ('pipeline',)
    return {name: subprocess.Popen([executable(name)] + common + list(NODE_PARAMS.get(name, ())),
                                   env=os.environ.copy(),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            for name in names}


def stop_graph(procs: dict[str, subprocess.Popen]) -> None:
    """
    Stop every process (SIGINT, then SIGKILL).

    Parameters
    ----------
    procs : dict
        From :func:`start_graph`.

    """
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def measure(mode: str, width: int, height: int, fps: float, seconds: float,
            flow_method: str, depth: int = 30, params: tuple[str, ...] = ()) -> dict:
    """
    Run one configuration and return its numbers.

    Parameters
    ----------
    mode : str
        ``'separate'`` or ``'pipeline'``.
    width, height : int
        Frame size.
    fps : float
        Camera rate.
    seconds : float
        Measured span.
    flow_method : str
        ``flow.method``.
    depth : int
        ``qos.depth`` of the nodes and of this benchmark's topics.
    params : tuple of str
        More ``NAME=VALUE`` node parameters (see :func:`start_graph`).

    Returns
    -------
    dict
        ``frames_sent``, ``frames_received``, ``lost``, ``fps``,
        ``latency_p50_ms``, ``latency_p95_ms`` and ``cpu_percent`` per process.

    """
    images = [numpy_to_image(img, 'bgr8', Header(frame_id='camera'))
              for img in synthetic_frames(width, height, 60)]
    node = Node(f'bench_{mode}_{width}')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Image, 'camera/image', qos)
    received: dict[int, float] = {}

    def on_vehicles(msg: PointCloud2) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        received[stamp] = time.time_ns()

    node.create_subscription(PointCloud2, 'vehicles', on_vehicles, qos)
    procs = start_graph(mode, flow_method, depth, params)
    try:
        deadline = time.monotonic() + 120
        while (pub.get_subscription_count() < 1 or node.count_publishers('vehicles') < 1) \
                and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        # Warm up (numba, first frames), then measure.
        sent: list[int] = []
        period = 1.0 / fps
        for phase, span in (('warmup', 3.0), ('measure', seconds)):
            if phase == 'measure':
                received.clear()
                sent.clear()
                cpu0 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
                wall0 = time.monotonic()
            start = time.monotonic()
            k = 0
            while time.monotonic() - start < span:
                due = start + k * period
                while time.monotonic() < due:
                    rclpy.spin_once(node, timeout_sec=max(0.0, due - time.monotonic()))
                msg = images[k % len(images)]
                now = time.time_ns()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
                pub.publish(msg)
                sent.append(now)
                k += 1
        wall = time.monotonic() - wall0
        # The machine's 1-minute load average at the end of the measured span.
        load = os.getloadavg()[0]
        cpu = {name: 100.0 * (cpu_seconds(p.pid) - cpu0[name]) / wall
               for name, p in procs.items()}
        # Drain until every measured frame is in (late vehicles of warm-up frames also land
        # in `received`, so its size says nothing): the last frame used to be cut off here.
        drain = time.monotonic() + 5.0
        while time.monotonic() < drain and not all(s in received for s in sent[-30:]):
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        stop_graph(procs)
        node.destroy_node()
    latencies = np.array([received[s] - s for s in sent if s in received]) * 1e-6
    got = len(latencies)
    # CPU of all processes per frame delivered: what two cores must hold under
    # 2 x 1000 / fps ms (80 ms at 25 fps); on a shared machine it moves less
    # with the other jobs than frames/s do.
    cpu_ms = sum(cpu.values()) * 10.0 * wall / got if got else None
    return {'mode': mode, 'size': f'{width}x{height}', 'camera_fps': fps,
            'frames_sent': len(sent), 'frames_received': got, 'lost': len(sent) - got,
            'lost_at': [k for k, s in enumerate(sent) if s not in received],
            'fps': got / seconds,
            'latency_p50_ms': float(np.percentile(latencies, 50)) if got else None,
            'latency_p95_ms': float(np.percentile(latencies, 95)) if got else None,
            'cpu_percent': {name: round(value, 1) for name, value in cpu.items()},
            'cpu_ms_per_frame': None if cpu_ms is None else round(cpu_ms, 1),
            'load_average': round(load, 2)}


def parse_size(text: str) -> tuple[int, int, float]:
    """
    Parse ``WxH@FPS``.

    Parameters
    ----------
    text : str
        For example ``640x480@30``.

    Returns
    -------
    tuple
        ``(width, height, fps)``.

    Raises
    ------
    argparse.ArgumentTypeError
        For any other form.

    """
    try:
        size, fps = text.split('@')
        width, height = size.split('x')
        return int(width), int(height), float(fps)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'size {text!r}: expected WxH@FPS') from err


def main() -> int:
    """
    Run every configuration and print the table (and JSON with --json).

    Returns
    -------
    int
        Exit status.

    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=10.0, help='measured span per run')
    parser.add_argument('--sizes', default='640x480@30,1280x720@25',
                        help='comma-separated WxH@FPS (default: %(default)s)')
    parser.add_argument('--modes', default='separate,pipeline',
                        help='comma-separated: separate, pipeline (default: %(default)s)')
    parser.add_argument('--flow-method', default='hs_pyramid', help='flow.method')
    parser.add_argument('--depth', type=int, default=30,
                        help='qos.depth of every node (reliable QoS; default: %(default)s)')
    parser.add_argument('--param', dest='params', action='append', default=[],
                        metavar='NAME=VALUE',
                        help='parameter given to every node as -p NAME:=VALUE (repeatable; '
                        'e.g. flow.scale=0.5)')
    parser.add_argument('--json', type=Path, help='also write the results as JSON')
    args = parser.parse_args()
    for param in args.params:
        if '=' not in param or not param.split('=', 1)[0]:
            parser.error(f'--param {param!r}: expected NAME=VALUE')
    sizes = [parse_size(s) for s in args.sizes.split(',')]
    rclpy.init()
    results = []
    try:
        for width, height, fps in sizes:
            for mode in args.modes.split(','):
                print(f'graph bench: {mode} {width}x{height}@{fps:g} ...', file=sys.stderr)
                results.append(measure(mode, width, height, fps, args.seconds,
                                       args.flow_method, args.depth, tuple(args.params)))
    finally:
        rclpy.try_shutdown()
    extra = ''.join(f', {param}' for param in args.params)
    print(f'flow.method={args.flow_method}{extra}, {os.cpu_count()} CPUs')
    print(f'{"mode":<9} {"size":>9} {"cam fps":>7} {"fps":>6} {"lost":>5} {"p50 ms":>7} '
          f'{"p95 ms":>7} {"CPU ms/frame":>12} {"load":>5}  CPU % per process')
    for r in results:
        p50 = '-' if r['latency_p50_ms'] is None else f'{r["latency_p50_ms"]:.1f}'
        p95 = '-' if r['latency_p95_ms'] is None else f'{r["latency_p95_ms"]:.1f}'
        cpu = ', '.join(f'{k} {v:.0f}' for k, v in r['cpu_percent'].items())
        per_frame = '-' if r['cpu_ms_per_frame'] is None else f'{r["cpu_ms_per_frame"]:.1f}'
        print(f'{r["mode"]:<9} {r["size"]:>9} {r["camera_fps"]:>7g} {r["fps"]:>6.1f} '
              f'{r["lost"]:>5} {p50:>7} {p95:>7} {per_frame:>12} {r["load_average"]:>5.1f}  {cpu}')
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
