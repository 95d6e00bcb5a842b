"""
Launch the four vspeed_ros nodes as separate processes (one camera).

    ros2 launch vspeed_ros vspeed.launch.py source:=road.mp4 calibration:=road.yaml

intake_node -> image_raw -> flow_node -> flow -> blob_node -> blobs -> speed_node ->
vehicles, markers, overlay; every topic is relative, so ``namespace:=cam1`` puts a
camera's graph under /cam1. Parameters come from ``params_file`` (default: the
installed config/vspeed.yaml); the arguments below override it.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

#: The nodes of one camera, in data-flow order: (executable, node name).
NODES = (('intake_node', 'intake_node'), ('flow_node', 'flow_node'),
         ('blob_node', 'blob_node'), ('speed_node', 'speed_node'))
#: The nodes that subscribe to image_raw: flow_node, blob_node (the motion evidence's
#: frames) and speed_node (which numbers the frames on camera_info, and holds image_raw
#: only from camera_info's match to its first message and while overlay is subscribed).
IMAGE_SUBSCRIBERS = 3


def generate_launch_description() -> LaunchDescription:
    """
    Return the launch description: arguments, then the four nodes.

    Returns
    -------
    launch.LaunchDescription
        The arguments namespace, source, calibration, report, params_file and
        use_sim_time, and one Node action per process.

    """
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the nodes and topics of this camera '
                                          '(e.g. cam1); empty: the root.'),
        DeclareLaunchArgument('source', default_value='',
                              description='What intake_node reads: a video file, an image '
                                          'directory or glob, a V4L2 device, an rtsp:// or '
                                          'http:// URL, or topic:NAME.'),
        DeclareLaunchArgument('calibration', default_value='',
                              description='Calibration YAML (camera_info and the road '
                                          'mapping); empty: speeds in px/s.'),
        DeclareLaunchArgument('report', default_value='',
                              description='Per-vehicle report JSON written by speed_node '
                                          '(CSV beside it); empty: none.'),
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution(
                                  [FindPackageShare('vspeed_ros'), 'config', 'vspeed.yaml']),
                              description='ROS 2 parameter file of every node '
                                          '(ros__parameters layout).'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Use /clock (bag replay) instead of the system '
                                          'clock.'),
    ]
    sim_time = ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool)
    # No frame lost while the processes start: flow_node subscribes to image_raw only
    # once blob_node subscribes to flow, blob_node to flow once speed_node subscribes to
    # blobs, and intake_node holds a file's (or a replayed topic's) first frame until
    # its three image_raw subscribers (flow_node, blob_node, speed_node) are matched: every link
    # is (wait_for_subscribers.mode auto: live cameras do not wait).
    overrides = {
        'intake_node': {'source': LaunchConfiguration('source'),
                        'calibration_path': LaunchConfiguration('calibration'),
                        'wait_for_subscribers.count': IMAGE_SUBSCRIBERS},
        'flow_node': {'wait_for_subscribers.output': True},
        'blob_node': {'wait_for_subscribers.output': True},
        # speed_node receives no 2.7 MB HD frame just to number it: camera_info does.
        'speed_node': {'calibration_path': LaunchConfiguration('calibration'),
                       'report.path': LaunchConfiguration('report'),
                       'frame_index.topic': 'camera_info'},
    }
    nodes = [
        Node(package='vspeed_ros', executable=executable, name=name,
             namespace=LaunchConfiguration('namespace'), output='screen',
             parameters=[LaunchConfiguration('params_file'),
                         {'use_sim_time': sim_time, **overrides.get(name, {})}])
        for executable, name in NODES]
    return LaunchDescription(arguments + nodes)
