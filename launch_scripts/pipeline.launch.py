"""
Launch the vspeed_ros ``pipeline``: the four nodes in one process (edge boxes, lowest latency).

    ros2 launch vspeed_ros pipeline.launch.py source:=road.mp4 calibration:=road.yaml

Same topics and parameters as vspeed.launch.py, but the frames pass between the
nodes by direct calls instead of DDS. The process holds several nodes, so it
gets no node name (each node keeps its own); the arguments set the shared
``/**`` parameters (source, calibration_path, report.path).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """
    Return the launch description: arguments, then the pipeline process.

    Returns
    -------
    launch.LaunchDescription
        The arguments namespace, source, calibration, report, params_file and
        use_sim_time, and the pipeline Node action.

    """
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the nodes and topics (e.g. cam1).'),
        DeclareLaunchArgument('source', default_value='',
                              description='What to read: a video file, an image directory '
                                          'or glob, a V4L2 device, an rtsp:// or http:// '
                                          'URL, or topic:NAME.'),
        DeclareLaunchArgument('calibration', default_value='',
                              description='Calibration YAML; empty: speeds in px/s.'),
        DeclareLaunchArgument('report', default_value='',
                              description='Per-vehicle report JSON (CSV beside it); empty: '
                                          'none.'),
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution(
                                  [FindPackageShare('vspeed_ros'), 'config', 'vspeed.yaml']),
                              description='ROS 2 parameter file of every node.'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Use /clock (bag replay) instead of the system '
                                          'clock.'),
    ]
    pipeline = Node(
        package='vspeed_ros', executable='pipeline', namespace=LaunchConfiguration('namespace'),
        output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                    value_type=bool),
                     'source': LaunchConfiguration('source'),
                     'calibration_path': LaunchConfiguration('calibration'),
                     'report.path': LaunchConfiguration('report')}])
    return LaunchDescription(arguments + [pipeline])
