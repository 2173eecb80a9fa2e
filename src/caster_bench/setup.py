"""ament_python package caster_bench (built by colcon from ros2_ws/, see scripts/setup.sh)."""

from glob import glob
import os
from xml.etree import ElementTree

from setuptools import find_packages, setup

package_name = 'caster_bench'
# colcon runs this file with the package directory as cwd; all paths below are relative to it.
here = os.path.dirname(os.path.abspath(__file__))
# One version, in package.xml (what ROS tools read); setup() takes it from there.
version = ElementTree.parse(os.path.join(here, 'package.xml')).getroot().findtext('version')

data_files = [
    # Marker that registers the package in the ament index (get_package_prefix, ros2 run).
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    # `caster-bench` on PATH: colcon's generated setup.bash prepends <prefix>/bin to PATH
    # when that directory holds a file (colcon_core.environment.path). bin/caster-bench is a
    # tiny wrapper that execs the real console script in <prefix>/lib/caster_bench/.
    ('bin', ['bin/caster-bench']),
    # `ros2` on PATH the same way (bin/ros2 -> lib/caster_bench/ros2): ros2cli's verbs on
    # rclpy where no ROS 2 installation is sourced (caster_bench.ros2cli).
    ('bin', ['bin/ros2']),
]
launch_files = sorted(f for f in glob('launch/*') if os.path.isfile(f))
if launch_files:
    data_files.append(('share/' + package_name + '/launch', launch_files))

setup(
    name=package_name,
    version=version,
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='caster-bench maintainers',
    maintainer_email='caster-bench@example.com',
    description='Virtual caster shimmy test bench: bench nodes and the caster-bench CLI',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'treadmill_node = caster_bench.nodes.treadmill_node:main',
            'pendulum_node = caster_bench.nodes.pendulum_node:main',
            'detector_node = caster_bench.nodes.detector_node:main',
            'recorder_node = caster_bench.nodes.recorder_node:main',
            'swivel_damper_node = caster_bench.nodes.swivel_damper_node:main',
            'caster-bench = caster_bench.cli.main:main',
            'ros2 = caster_bench.ros2cli.main:main',
        ],
    },
)
