"""ament_python package caster_sim (built by colcon from ros2_ws/, see scripts/setup.sh)."""

from glob import glob
import os
from xml.etree import ElementTree

from setuptools import find_packages, setup

package_name = 'caster_sim'
# colcon runs this file with the package directory as cwd; all paths below are relative to it.
here = os.path.dirname(os.path.abspath(__file__))
# One version, in package.xml (what ROS tools read); setup() takes it from there.
version = ElementTree.parse(os.path.join(here, 'package.xml')).getroot().findtext('version')

setup(
    name=package_name,
    version=version,
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        # Marker that registers the package in the ament index (get_package_prefix, ros2 run).
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # config/ is a symlink to the repository's top-level config/: every parameter YAML
        # lands in share/caster_sim/config (get_package_share_directory('caster_sim')).
        # An empty list still creates the directory.
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='caster-bench maintainers',
    maintainer_email='caster-bench@example.com',
    description='Caster shimmy simulator: physics model, sim_node and swivel_rig_node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = caster_sim.nodes.sim_node:main',
            'swivel_rig_node = caster_sim.nodes.swivel_rig_node:main',
        ],
    },
)
