"""
CPU of the big messages between the nodes at 1280x720, 25 frames/s: speed_node and the flow link.

    python bench/message_cost.py speed [--frame-index camera_info] [--seconds 10]
    python bench/message_cost.py flow [--seconds 10]

``speed``: starts speed_node (reliable, depth 5, ``frame_index.topic`` as
given) and feeds it a 1280x720 bgr8 ``image_raw``, its ``camera_info`` and
an empty ``blobs`` table per frame; prints speed_node's CPU per frame
(``/proc/<pid>/stat``). ``flow``: a child process subscribes to a 1280x720
32FC2 flow and decodes it as blob_node does (``decode_image``); this process
encodes (``numpy_to_image``) and publishes it; prints the CPU per frame of
each side and its minor page faults. Both run this checkout's code (source
its ``launch_scripts/env.sh``), so two checkouts compare in turn on one
machine. Not a test: numbers depend on the machine and its load.
"""

import argparse
import inspect
import os
from pathlib import Path
import resource
import subprocess
import sys
import time

from graph import cpu_seconds
import numpy as np
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.intake.allocator import keep_freed_memory
from vspeed_ros.ros.codec import numpy_to_image, seconds_to_stamp, table_to_cloud
from vspeed_ros.ros.node_diagnostics import DropCounter
from vspeed_ros.ros.node_links import decode_image

WIDTH, HEIGHT, FPS = 1280, 720, 25.0
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                 reliability=ReliabilityPolicy.RELIABLE)
#: Frames sent before the measured ones.
WARMUP = 10


def own_usage() -> tuple[float, int]:
    """
    Return this process's CPU seconds and minor page faults so far.

    Returns
    -------
    tuple
        ``(seconds, faults)``.

    """
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime, usage.ru_minflt


def paced(count: int):
    """
    Yield ``0 .. count - 1`` at the camera rate.

    Parameters
    ----------
    count : int
        Frames.

    Yields
    ------
    int
        The frame number, at its time.

    """
    start = time.monotonic()
    for k in range(count):
        time.sleep(max(0.0, start + k / FPS - time.monotonic()))
        yield k


def speed_cost(frame_index: str, seconds: float) -> str:
    """
    Measure speed_node's CPU per frame.

    Parameters
    ----------
    frame_index : str
        Its ``frame_index.topic``.
    seconds : float
        Measured span.

    Returns
    -------
    str
        The result line.

    """
    executable = Path(os.environ['VSPEED_ROOT']) / 'install/vspeed_ros/lib/vspeed_ros/speed_node'
    proc = subprocess.Popen([str(executable), '--ros-args', '-p', 'qos.reliability:=reliable',
                             '-p', 'qos.depth:=5', '-p', f'frame_index.topic:={frame_index}',
                             '--log-level', 'warn'])
    node = rclpy.create_node('message_cost_speed')
    images = node.create_publisher(Image, 'image_raw', QOS)
    infos = node.create_publisher(CameraInfo, 'camera_info', QOS)
    blobs = node.create_publisher(PointCloud2, 'blobs', QOS)
    frame = np.random.default_rng(0).integers(0, 256, (HEIGHT, WIDTH, 3), np.uint8)
    empty = np.zeros(0, BLOB_DTYPE)
    try:
        deadline = time.monotonic() + 60.0
        while blobs.get_subscription_count() < 1 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        time.sleep(1.0)
        count = int(seconds * FPS)
        for k in paced(WARMUP + count):
            if k == WARMUP:
                cpu0 = cpu_seconds(proc.pid)
            header = Header(stamp=seconds_to_stamp(time.time()), frame_id='camera')
            infos.publish(CameraInfo(header=header, width=WIDTH, height=HEIGHT))
            images.publish(numpy_to_image(frame, 'bgr8', header))
            blobs.publish(table_to_cloud(empty, header))
        cpu = cpu_seconds(proc.pid) - cpu0
    finally:
        proc.terminate()
        proc.wait(10)
        node.destroy_node()
    return (f'speed_node, frame_index.topic {frame_index}: {cpu / count * 1e3:.2f} ms of CPU '
            f'a frame ({count} frames, load {os.getloadavg()[0]:.1f})')


def flow_receiver(count: int) -> None:
    """
    Receive and decode ``count`` flows after the warm-up; print the CPU per frame.

    Parameters
    ----------
    count : int
        Measured frames.

    """
    node = rclpy.create_node('message_cost_flow_sub')
    drops = DropCounter(node.get_logger())
    seen = []
    start: list[tuple[float, int]] = []

    def on_flow(msg: Image) -> None:
        if len(seen) == WARMUP:
            start.append(own_usage())
        seen.append(1)
        # As blob_node: a view of the message where this checkout's codec makes one.
        decode_image(msg, drops, max_pixels=WIDTH * HEIGHT, encodings=('32FC2',), **COPY)

    node.create_subscription(Image, 'flow_cost', on_flow, QOS)
    while len(seen) < WARMUP + count:
        rclpy.spin_once(node, timeout_sec=1.0)
    cpu, faults = own_usage()
    frames = count - 1
    print(f'receive + decode: {(cpu - start[0][0]) / frames * 1e3:.2f} ms of CPU a frame, '
          f'{(faults - start[0][1]) / frames:.0f} page faults', flush=True)
    node.destroy_node()


def flow_cost(seconds: float) -> str:
    """
    Measure the flow link: encode + publish here, receive + decode in a child.

    Parameters
    ----------
    seconds : float
        Measured span.

    Returns
    -------
    str
        The publishing side's line (the child prints its own).

    """
    count = int(seconds * FPS)
    child = subprocess.Popen([sys.executable, __file__, 'flow-receiver', str(count)])
    node = rclpy.create_node('message_cost_flow_pub')
    publisher = node.create_publisher(Image, 'flow_cost', QOS)
    flow = np.random.default_rng(0).standard_normal((HEIGHT, WIDTH, 2)).astype(np.float32)
    try:
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        spent = 0.0
        for k in paced(WARMUP + count + 5):
            before = own_usage()[0]
            header = Header(stamp=seconds_to_stamp(1.0 + k / FPS))
            publisher.publish(numpy_to_image(flow, '32FC2', header))
            if WARMUP <= k < WARMUP + count:
                spent += own_usage()[0] - before
        child.wait(60)
    finally:
        if child.poll() is None:
            child.kill()
        node.destroy_node()
    return (f'encode + publish: {spent / count * 1e3:.2f} ms of CPU a frame '
            f'(load {os.getloadavg()[0]:.1f})')


def _copy_setting() -> dict:
    """Return blob_node's ``decode_image`` copy argument (False), where this checkout has it."""
    return {'copy': False} if 'copy' in inspect.signature(decode_image).parameters else {}


COPY = _copy_setting()


def main() -> int:
    """Run one measurement; print its line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('what', choices=('speed', 'flow', 'flow-receiver'))
    parser.add_argument('count', nargs='?', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--frame-index', default='image_raw',
                        choices=('image_raw', 'camera_info'))
    parser.add_argument('--seconds', type=float, default=10.0)
    options = parser.parse_args()
    keep_freed_memory()
    rclpy.init()
    try:
        if options.what == 'flow-receiver':
            flow_receiver(options.count)
        elif options.what == 'speed':
            print(speed_cost(options.frame_index, options.seconds))
        else:
            print(flow_cost(options.seconds))
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
