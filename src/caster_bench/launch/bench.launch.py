"""The caster shimmy bench on a full ROS 2 install: ``ros2 launch caster_bench bench.launch.py``.

Starts exactly what ``caster-bench run`` starts, from the same definition
(:func:`caster_bench.bench.definition.bench_nodes`): the simulator (publishing /clock at
``real_time_factor``), the treadmill, the pendulum and the shimmy detector, each with the
parameter files defaults.yaml and case<N>.yaml of share/caster_sim/config and
``use_sim_time`` for all but the simulator, and the recorder (bags in ./bags). Then drive
it as usual (in the default install too: the workspace's ros2, caster_bench.ros2cli)::

    ros2 launch caster_bench bench.launch.py case:=1 real_time_factor:=1.0
    ros2 param set /treadmill speed 2.5
    ros2 service call /pendulum/fire std_srvs/srv/Trigger
    ros2 topic echo /shimmy/verdict

Launch arguments: ``case`` (1 to 7, default 1), ``real_time_factor`` (default 1.0),
``speed`` (roller speed set point at start, m/s, default 0.0), ``damper_gain`` (N m s/rad,
0 to 100; above 0 the swivel damper joins the bench with that velocity feedback gain, as
``caster-bench run --damper G``; default 0.0: no damper).
"""

from ament_index_python.packages import get_package_share_directory
from caster_bench.bench.definition import bench_nodes, CONFIG_PACKAGE, DEFAULT_BAG_DIR
from caster_sim.physics.actuator import check_value
from caster_sim.physics.params import ParamSpec, SPEED_MAX_MPS
from caster_sim.ros.contract import TREADMILL_NODE
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import os

SPEED = ParamSpec('m/s', 'roller speed set point', 0.0, SPEED_MAX_MPS)   # as caster-bench run


def _argument(context, name, check):
    """Return the launch argument ``name`` through ``check``; a bad one is one line naming it.

    Checked here, before any node starts: a node refusing its value at start (exit 2) would
    leave the others running without it (a bench without its damper, whose simulator
    waits for the damper's torque, runs on frozen).
    """
    text = LaunchConfiguration(name).perform(context)
    try:
        return check(text)
    except ValueError as exc:
        raise ValueError(f'{name}:={text}: {exc}') from None


def _whole(text):
    if not text.strip().lstrip('+-').isdigit():
        raise ValueError('not a whole number')
    return int(text)


def _number(text):
    try:
        return float(text)
    except ValueError:
        raise ValueError('not a number') from None


def _bench(context):
    case = _argument(context, 'case', _whole)
    real_time_factor = _argument(context, 'real_time_factor', _number)
    speed = _argument(context, 'speed', lambda t: SPEED.check('speed', _number(t)))
    damper_gain = _argument(context, 'damper_gain', lambda t: check_value('gain', t))
    damper = {'gain': damper_gain} if damper_gain != 0.0 else None
    config_dir = os.path.join(get_package_share_directory(CONFIG_PACKAGE), 'config')
    # the recorder writes below ./bags (as caster-bench run) and refuses a missing directory
    os.makedirs(DEFAULT_BAG_DIR, exist_ok=True)
    actions = []
    for proc in bench_nodes(case, real_time_factor, config_dir=config_dir, damper=damper):
        overrides = dict(proc.parameters)
        if proc.name == TREADMILL_NODE:
            overrides['speed'] = speed
        actions.append(Node(package=proc.package, executable=proc.executable, name=proc.name,
                            parameters=[*proc.params_files, overrides], output='screen'))
    return actions


def generate_launch_description():
    """Describe the bench: its nodes from caster_bench.bench.definition."""
    return LaunchDescription([
        DeclareLaunchArgument('case', default_value='1',
                              description='Table II case preset (1 to 7)'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='simulated seconds per wall second'),
        DeclareLaunchArgument('speed', default_value='0.0',
                              description='roller speed set point at start [m/s]'),
        DeclareLaunchArgument('damper_gain', default_value='0.0',
                              description='swivel damper velocity feedback gain [N m s/rad] '
                              '(0: no damper)'),
        OpaqueFunction(function=_bench),
    ])
