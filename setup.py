"""Build and install vspeed_ros as an ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'vspeed_ros'

# Every executable that `ros2 run vspeed_ros <name>` finds under lib/vspeed_ros.
CONSOLE_SCRIPTS = [
    'intake_node = vspeed_ros.ros.intake_node:main',
    'flow_node = vspeed_ros.ros.flow_node:main',
    'blob_node = vspeed_ros.ros.blob_node:main',
    'speed_node = vspeed_ros.ros.speed_node:main',
    'pipeline = vspeed_ros.ros.pipeline:main',
    'bag_play = vspeed_ros.ros.bag_play:main',
    'bag_record = vspeed_ros.ros.bag_record:main',
    'video_to_bag = vspeed_ros.cli.video_to_bag:main',
    'estimate = vspeed_ros.cli.estimate:main',
    'calibrate = vspeed_ros.cli.calibrate:main',
    'simulate = vspeed_ros.cli.simulate:main',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob('launch_scripts/*.launch.py')),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='vspeed_ros developers',
    maintainer_email='vspeed@example.org',
    description='Vehicle speed from a fixed traffic camera, as ROS 2 nodes and tools.',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'hypothesis']},
    entry_points={'console_scripts': CONSOLE_SCRIPTS},
)
