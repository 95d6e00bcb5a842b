"""
The ROS 2 launch system for tests: found or skipped, launch tests run, a graph observer.

``launch``, ``launch_ros`` and ``launch_testing`` have no PyPI wheels. ``make
setup`` installs the Jazzy wheels vendored in ``../shared/vendor/ros2-launch-jazzy``
into ``build/launch-extras`` (pip ``--target``, apart from the venv: the
launch_testing pytest plugin does not load under pytest 9, so it must not be
on pytest's path at start). :func:`require_launch` puts that folder on
``sys.path`` (a ROS install's own launch is used as it is) or skips with the
reason. ``launch_ros`` imports ``composition_interfaces.srv`` (composable
nodes), a message package without a wheel: when it is missing, a module
whose service types refuse to be used stands in for it (vspeed_ros loads no
composable node).

Launch tests follow the ROS convention (``generate_test_description`` with
``ReadyToTest``, active tests, ``@post_shutdown_test`` tests checking exit
codes), in files under ``test/launch_tests/`` that :func:`run_launch_test` runs
with ``launch_testing_ros.LaunchTestRunner``, as the ``launch_test`` command
does.
"""

import importlib.util
import os
from pathlib import Path
import sys
import threading
import time
import types
from typing import Any, Callable

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
#: Where ``make setup`` installs the vendored launch wheels.
LAUNCH_EXTRAS = REPO_ROOT / 'build' / 'launch-extras'
#: The vendored wheels (beside the repository, else the workplace's, as the Makefile).
_BESIDE = REPO_ROOT.parent / 'shared' / 'vendor' / 'ros2-launch-jazzy'
LAUNCH_VENDOR = next((path for path in (_BESIDE, Path('/work/shared/vendor/ros2-launch-jazzy'))
                      if path.is_dir()), _BESIDE)
#: The launch test files.
LAUNCH_TESTS = Path(__file__).resolve().parent / 'launch_tests'


class _NoCompositionService:
    """A composition_interfaces service type that cannot be used (no wheel)."""

    class Request:
        """Refuse to build a request."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            raise RuntimeError('composition_interfaces has no wheel: composable nodes '
                               'cannot be loaded here')

    Response = Request


def _provide_composition_interfaces() -> None:
    """Register a stand-in ``composition_interfaces.srv`` when the real one is missing."""
    try:
        import composition_interfaces.srv  # noqa: F401
        return
    except ImportError:
        pass
    package = types.ModuleType('composition_interfaces')
    srv = types.ModuleType('composition_interfaces.srv')
    for name in ('LoadNode', 'UnloadNode', 'ListNodes'):
        setattr(srv, name, type(name, (_NoCompositionService,), {}))
    package.srv = srv
    sys.modules['composition_interfaces'] = package
    sys.modules['composition_interfaces.srv'] = srv


def launch_missing() -> str | None:
    """
    Make the launch system importable, or say why it is not.

    Returns
    -------
    str or None
        None when ``launch``, ``launch_ros`` and ``launch_testing_ros``
        import; else the reason, naming what to do.

    """
    if LAUNCH_EXTRAS.is_dir() and str(LAUNCH_EXTRAS) not in sys.path:
        sys.path.append(str(LAUNCH_EXTRAS))
    _provide_composition_interfaces()
    try:
        import launch  # noqa: F401
        import launch_ros  # noqa: F401
        import launch_testing_ros  # noqa: F401
    except ImportError as err:
        where = (f'{LAUNCH_VENDOR} is there: run make setup' if LAUNCH_VENDOR.is_dir() else
                 f'{LAUNCH_VENDOR} not found (make setup installs the wheels from it)')
        return f'the ROS 2 launch system is not installed ({err}); {where}'
    return None


def require_launch() -> None:
    """Skip the calling test when the launch system cannot be imported, with the reason."""
    reason = launch_missing()
    if reason is not None:
        pytest.skip(reason)


def _describe(result: Any) -> list[str]:
    """Return the failures and errors of a unittest result as text."""
    return [f'{case.id()}:\n{text}' for case, text in result.failures + result.errors]


def run_launch_test(path: Path) -> None:
    """
    Run one launch test file with launch_testing_ros, as ``launch_test path`` does.

    Parameters
    ----------
    path : pathlib.Path
        A file with ``generate_test_description`` and unittest cases.

    Raises
    ------
    AssertionError
        Naming every failed or erroring test case with its traceback, or
        saying that the launch stopped before the active tests finished.

    """
    from launch_testing.loader import LoadTestsFromPythonModule
    from launch_testing_ros import LaunchTestRunner

    spec = importlib.util.spec_from_file_location(f'launch_test_{path.stem}', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    runner = LaunchTestRunner(LoadTestsFromPythonModule(module, name=path.stem))
    runner.validate()
    from launch_testing.test_result import SkipResult
    problems = []
    for run, result in runner.run().items():
        # One result per run, the active and post-shutdown tests merged; a FailResult
        # (the launch stopped first) fails every case with the reason.
        if isinstance(result, SkipResult):
            pytest.skip(str(result.skipped[0][1]) if result.skipped else f'{run} skipped')
        problems += _describe(result)
        if not result.wasSuccessful() and not problems:
            problems.append(f'{run}: failed')
        if not result.testsRun:
            problems.append(f'{run}: no test ran')
    assert not problems, '\n\n'.join(problems)


def process_environment(pid: int) -> dict[str, str]:
    """
    Return the environment a running process was started with.

    Parameters
    ----------
    pid : int
        The process.

    Returns
    -------
    dict
        ``/proc/<pid>/environ`` as ``{name: value}``.

    """
    raw = Path(f'/proc/{pid}/environ').read_bytes()
    pairs = (item.decode(errors='replace').partition('=') for item in raw.split(b'\0') if item)
    return {name: value for name, _, value in pairs}


def alive(pid: int) -> bool:
    """
    Tell whether a process id still names a process that has not been reaped.

    Parameters
    ----------
    pid : int
        The process.

    Returns
    -------
    bool
        True while ``/proc/<pid>`` exists and is not a zombie.

    """
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return stat.rpartition(')')[2].split()[0] != 'Z'


class Observer:
    """
    A test node beside a launched graph: diagnostics, table topics, parameters.

    It spins its own context on a background thread, so a test waits with
    :meth:`wait_for` while callbacks run.

    Parameters
    ----------
    tables : list of str
        ``PointCloud2`` topics (absolute names) whose messages are kept, by
        topic, as ``(stamp_ns, message)``; reliable.
    transient_local : bool
        Subscribe to the tables transient_local (their publishers' durability
        under a replay parameter file) instead of volatile (the defaults).

    """

    def __init__(self, tables: list[str] = (), transient_local: bool = False) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import PointCloud2

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('launch_test_observer', context=self.context)
        self._lock = threading.Lock()
        #: The last status of every node, by its full name.
        self.status: dict[str, dict[str, str]] = {}
        #: The message of the last status, by node name.
        self.messages: dict[str, str] = {}
        #: Messages per table topic, ``(stamp_ns, msg)``.
        self.tables: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in tables}
        self.last_image_ns: int | None = None
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                         else DurabilityPolicy.VOLATILE)
        for topic in tables:
            self.node.create_subscription(PointCloud2, topic,
                                          lambda msg, t=topic: self._on_table(t, msg), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        """Spin until the context shuts down."""
        from rclpy.executors import ExternalShutdownException
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass

    def _on_diagnostics(self, msg: Any) -> None:
        with self._lock:
            for status in msg.status:
                self.status[status.name] = {kv.key: kv.value for kv in status.values}
                self.messages[status.name] = status.message

    def _on_table(self, topic: str, msg: Any) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            self.tables[topic].append((stamp, msg))

    def _on_image(self, msg: Any) -> None:
        with self._lock:
            self.last_image_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def watch_images(self, topic: str) -> None:
        """
        Subscribe to an image topic (best effort) to learn the stamp of its last frame.

        Subscribe only once intake_node has started publishing: before, the
        subscription would count among the subscribers it waits for.

        Parameters
        ----------
        topic : str
            Absolute image topic.

        """
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Image
        self.node.create_subscription(Image, topic, self._on_image, qos_profile_sensor_data)

    def value(self, node: str, key: str, default: str = '') -> str:
        """
        Return a value of a node's last diagnostics status.

        Parameters
        ----------
        node : str
            Full node name (``/cam1/speed_node``).
        key : str
            The value's key (``frames``).
        default : str
            Returned while no status came.

        Returns
        -------
        str
            The value.

        """
        with self._lock:
            return self.status.get(node, {}).get(key, default)

    def stamps(self, topic: str) -> list[int]:
        """
        Return the header stamps, in ns, of the messages received on a table topic.

        Parameters
        ----------
        topic : str
            One of the ``tables`` topics.

        Returns
        -------
        list of int
            In arrival order.

        """
        with self._lock:
            return [stamp for stamp, _ in self.tables[topic]]

    @staticmethod
    def wait_for(predicate: Callable[[], bool], timeout: float) -> bool:
        """
        Poll a condition until it holds or ``timeout`` seconds pass.

        Parameters
        ----------
        predicate : callable
            The condition.
        timeout : float
            Upper bound in seconds.

        Returns
        -------
        bool
            Whether it held in time.

        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.1)
        return predicate()

    def parameters(self, node: str, names: list[str], timeout: float = 60.0) -> dict[str, Any]:
        """
        Ask a running node for parameter values (its ``get_parameters`` service).

        Parameters
        ----------
        node : str
            Full node name.
        names : list of str
            Parameters to read.
        timeout : float
            Seconds to wait for the service and the answer.

        Returns
        -------
        dict
            ``{name: value}`` (Python values).

        Raises
        ------
        AssertionError
            When the node does not answer in time.

        """
        from rclpy.parameter import parameter_value_to_python
        from rclpy.parameter_client import AsyncParameterClient
        client = AsyncParameterClient(self.node, node)
        assert client.wait_for_services(timeout_sec=timeout), f'{node}: no parameter service'
        future = client.get_parameters(names)
        assert self.wait_for(future.done, timeout), f'{node}: get_parameters did not answer'
        values = future.result().values
        return {name: parameter_value_to_python(value) for name, value in zip(names, values)}

    def topics(self) -> dict[str, list[str]]:
        """
        Return the topics of the graph with their types.

        Returns
        -------
        dict
            ``{name: [type, ...]}``.

        """
        return dict(self.node.get_topic_names_and_types())

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)


def replay_params(path: Path, depth: int, **intake: Any) -> Path:
    """
    Write a parameter file for a lossless replay: config/vspeed.yaml with replay QoS.

    Parameters
    ----------
    path : pathlib.Path
        Where to write it.
    depth : int
        ``qos.depth``: at least the frames replayed, so that no reader's
        history (keep last) overflows however far a node falls behind.
    **intake
        More intake_node parameters (``end_frame``...).

    Returns
    -------
    pathlib.Path
        ``path``: every default, with reliable, transient_local QoS of the
        given depth on every node, intake_node's ``rate: 0.0`` (the next
        frame once the last one is acknowledged) and the given parameters.

    """
    import yaml
    document = yaml.safe_load((REPO_ROOT / 'config' / 'vspeed.yaml').read_text())
    document['/**']['ros__parameters']['qos'].update(
        reliability='reliable', depth=depth, durability='transient_local')
    document['/**/intake_node']['ros__parameters'].update(rate=0.0, **intake)
    path.write_text(yaml.safe_dump(document))
    return path


def installed_launch_file(name: str) -> str:
    """
    Return the path of an installed launch file, where ``ros2 launch vspeed_ros NAME`` finds it.

    Parameters
    ----------
    name : str
        File name (``vspeed.launch.py``).

    Returns
    -------
    str
        ``<share>/vspeed_ros/launch/<name>`` from the ament index.

    """
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory('vspeed_ros')) / 'launch' / name)


def launch_test_setup() -> list[Any]:
    """
    Return the actions every launch test description starts with.

    Returns
    -------
    list
        Loopback-only discovery and the test's ``ROS_DOMAIN_ID`` for every
        process launched after them, and 30 s (a loaded machine) from SIGINT
        to SIGTERM at shutdown instead of 5.

    """
    from launch.actions import SetEnvironmentVariable, SetLaunchConfiguration
    return [SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
            SetEnvironmentVariable('ROS_DOMAIN_ID', os.environ['ROS_DOMAIN_ID']),
            SetLaunchConfiguration('sigterm_timeout', '30')]


def launch_test_dir() -> Path:
    """
    Return the folder a launch test writes to (set by the pytest test that runs it).

    Returns
    -------
    pathlib.Path
        ``$VSPEED_LAUNCH_TMP``.

    Raises
    ------
    unittest.SkipTest
        When the variable is not set (the file was run on its own).

    """
    import unittest
    if 'VSPEED_LAUNCH_TMP' not in os.environ or 'VSPEED_SHARED_DATA' not in os.environ:
        raise unittest.SkipTest('run by test/test_launch_system.py (VSPEED_LAUNCH_TMP, '
                                'VSPEED_SHARED_DATA)')
    return Path(os.environ['VSPEED_LAUNCH_TMP'])


def shared_clip(name: str) -> str:
    """
    Return the path of a shared traffic clip.

    Parameters
    ----------
    name : str
        File name under ``traffic/``.

    Returns
    -------
    str
        ``$VSPEED_SHARED_DATA/traffic/<name>``.

    """
    return str(Path(os.environ['VSPEED_SHARED_DATA']) / 'traffic' / name)


def check_environment(testcase: Any, proc_info: Any, expected: int) -> None:
    """
    Assert every launched process runs with loopback-only DDS in the test's domain.

    Parameters
    ----------
    testcase : unittest.TestCase
        For the assertions.
    proc_info : launch_testing.proc_info_handler.ActiveProcInfoHandler
        The launched processes (their start events carry the pid).
    expected : int
        How many processes the test launches: waited for (the processes of
        nested includes start after ReadyToTest).

    """
    started = Observer.wait_for(lambda: len(list(proc_info)) >= expected, 120.0)
    testcase.assertTrue(started, [info.process_name for info in proc_info])
    for info in list(proc_info):
        if alive(info.pid):
            env = process_environment(info.pid)
            testcase.assertEqual(env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'), 'LOCALHOST',
                                 info.process_name)
            testcase.assertEqual(env.get('ROS_DOMAIN_ID'), os.environ['ROS_DOMAIN_ID'],
                                 info.process_name)


def check_shutdown(testcase: Any, proc_info: Any, expected: int) -> None:
    """
    Assert that every launched process exited with status 0 and none is left.

    Parameters
    ----------
    testcase : unittest.TestCase
        For the assertions.
    proc_info : launch_testing.proc_info_handler.ProcInfoHandler
        The exit events of the launched processes.
    expected : int
        How many processes the test launched.

    """
    from launch_testing.asserts import assertExitCodes
    infos = list(proc_info)
    testcase.assertEqual(len(infos), expected, [i.process_name for i in infos])
    assertExitCodes(proc_info)
    for info in infos:
        testcase.assertFalse(alive(info.pid), f'{info.process_name} (pid {info.pid}) left')
