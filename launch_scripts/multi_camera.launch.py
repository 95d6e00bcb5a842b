"""
Launch two cameras, one namespace each (/cam1, /cam2), by including vspeed.launch.py.

    ros2 launch vspeed_ros multi_camera.launch.py \
        cam1_source:=rtsp://cam1/stream cam1_calibration:=cam1.yaml \
        cam2_source:=rtsp://cam2/stream cam2_calibration:=cam2.yaml

Each camera gets its own intake, flow, blob and speed nodes and topics
(/cam1/vehicles, /cam2/vehicles...); the shared parameter file applies to both
(its sections match nodes in any namespace). Add cameras by adding entries to
CAMERAS. Run them on different hosts by launching vspeed.launch.py with a
namespace on each: DDS carries the topics.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

#: The cameras: one namespace each.
CAMERAS = ('cam1', 'cam2')


def generate_launch_description() -> LaunchDescription:
    """
    Return the launch description: per-camera arguments and includes.

    Returns
    -------
    launch.LaunchDescription
        ``<cam>_source``, ``<cam>_calibration`` and ``<cam>_report`` for each
        camera, ``params_file`` and ``use_sim_time``, and one
        vspeed.launch.py include per camera.

    """
    share = FindPackageShare('vspeed_ros')
    actions = [
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution([share, 'config',
                                                                  'vspeed.yaml']),
                              description='ROS 2 parameter file of every node of every '
                                          'camera.'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Use /clock (bag replay) instead of the system '
                                          'clock.'),
    ]
    for camera in CAMERAS:
        actions += [
            DeclareLaunchArgument(f'{camera}_source', default_value='',
                                  description=f'What intake_node of {camera} reads (file, '
                                              f'device, URL, topic:NAME).'),
            DeclareLaunchArgument(f'{camera}_calibration', default_value='',
                                  description=f'Calibration YAML of {camera}.'),
            DeclareLaunchArgument(f'{camera}_report', default_value='',
                                  description=f'Report JSON of {camera}; empty: none.'),
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(
                    PathJoinSubstitution([share, 'launch', 'vspeed.launch.py'])),
                launch_arguments={
                    'namespace': camera,
                    'source': LaunchConfiguration(f'{camera}_source'),
                    'calibration': LaunchConfiguration(f'{camera}_calibration'),
                    'report': LaunchConfiguration(f'{camera}_report'),
                    'params_file': LaunchConfiguration('params_file'),
                    'use_sim_time': LaunchConfiguration('use_sim_time'),
                }.items()),
        ]
    return LaunchDescription(actions)
