"""
The launch files under the real ROS 2 launch system, as ``ros2 launch`` runs them.

Each case is a launch_testing file under test/launch_tests/ (generate_test_description,
active tests, post-shutdown tests), run by launch_testing_ros's runner: the
vendored launch_testing pytest plugin does not load under pytest 9. Skipped,
with the reason, when the launch system is not installed (``make setup``
installs it from ../shared/vendor/ros2-launch-jazzy).
"""

from launch_support import LAUNCH_TESTS, require_launch, run_launch_test
import pytest


#: The launch test files of test/launch_tests/, one per case.
CASES = ('one_camera_launch', 'replay_launch', 'multi_camera_launch', 'pipeline_launch',
         'sim_time_bag_launch')


@pytest.mark.parametrize('name', CASES)
def test_launch_file(name, tmp_path, shared_data, monkeypatch):
    require_launch()
    monkeypatch.setenv('VSPEED_LAUNCH_TMP', str(tmp_path))
    monkeypatch.setenv('VSPEED_SHARED_DATA', str(shared_data))
    run_launch_test(LAUNCH_TESTS / f'{name}.py')
