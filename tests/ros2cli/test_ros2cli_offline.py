"""The ros2 command's parts that need no DDS: formats, errors, hand-over, launch evaluation.

Expected texts are ros2cli's and rosidl_runtime_py's formats written out here (from their
Jazzy sources), not the output of the code under test.
"""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
import textwrap

import pytest

from caster_bench.ros2cli import native
from caster_bench.ros2cli.convert import message_to_csv, message_to_yaml, set_message_fields


def _ros2(*args, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(['ros2', *args], capture_output=True, text=True, timeout=60,
                          env=env or dict(os.environ), stdin=subprocess.DEVNULL, **kw)


def _stdout_of(*args, **kw) -> str:
    """Run ``ros2 ARGS``, which must exit 0; its standard output."""
    r = _ros2(*args, **kw)
    assert r.returncode == 0, (args, r.stderr)
    return r.stdout


def test_messages_print_as_ros2_topic_echo_prints_them():
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    m = Float64MultiArray(data=[1.0, float('nan'), 2.5])
    m.layout.dim.append(MultiArrayDimension(label='a,b,c', size=3, stride=3))
    assert message_to_yaml(m) == textwrap.dedent('''\
        layout:
          dim:
          - label: a,b,c
            size: 3
            stride: 3
          data_offset: 0
        data:
        - 1.0
        - .nan
        - 2.5
        ''')
    imu = Imu()
    imu.header.frame_id = 'swivel_link'
    text = message_to_yaml(imu)
    assert text.startswith('header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: '
                           'swivel_link\norientation:\n  x: 0.0\n')
    assert 'orientation_covariance:\n- 0.0\n' in text
    assert message_to_yaml(m, no_arr=True).endswith("data: '<sequence type: double, "
                                                    "length: 3>'\n")
    assert message_to_yaml(m, truncate_length=1).endswith("data:\n- 1.0\n- '...'\n")
    assert message_to_csv(m) == 'a,b,c,3,3,0,1.0,nan,2.5'


def test_yaml_values_fill_a_message_as_ros2_topic_pub_does():
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64MultiArray
    w = WrenchStamped()
    stamps = set_message_fields(w, {'header': 'auto', 'wrench': {'torque': {'z': -0.5}}},
                                expand_header_auto=True)
    assert w.wrench.torque.z == -0.5 and len(stamps) == 1
    m = Float64MultiArray()
    set_message_fields(m, {'data': [1, 2], 'layout': {'dim': [{'label': 'x', 'size': 2}]}})
    assert list(m.data) == [1.0, 2.0] and m.layout.dim[0].label == 'x'
    with pytest.raises(AttributeError):
        set_message_fields(m, {'nope': 1})


def test_what_is_not_provided_says_so_in_one_line_and_exits_2():
    for args in (['action', 'list'], ['bag', 'play', 'x'], ['topic', 'bw', '/x'],
                 ['bag', 'record', '-a', '--regex', 'x']):
        r = _ros2(*args)
        assert r.returncode == 2, (args, r)
        assert 'not provided' in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert 'Traceback' not in r.stderr + r.stdout
    r = _ros2('nonsense')
    assert r.returncode == 2 and 'invalid choice' in r.stderr


def test_ros2cli_messages_for_bad_input():
    r = _ros2('run', 'no_such_package', 'x')
    assert (r.returncode, r.stderr.strip()) == (1, "Package 'no_such_package' not found")
    r = _ros2('run', 'caster_sim', 'no_such_exe')
    assert (r.returncode, r.stderr.strip()) == (1, 'No executable found')
    r = _ros2('interface', 'show', 'std_srvs/srv/Nope')
    assert r.returncode == 1 and 'Could not find the interface' in r.stderr
    r = _ros2('service', 'call', '/x', 'std_srvs/srv/Nope')
    assert (r.returncode, r.stderr.strip()) == (1, 'The passed service type is invalid')
    r = _ros2('service', 'call', '/x', 'std_srvs/srv/Trigger', '{a: [1')
    assert r.returncode == 1 and 'not valid YAML' in r.stderr and 'Traceback' not in r.stderr
    r = _ros2('service', 'call', '/x', 'std_srvs/srv/Trigger', '{nope: 1}')
    assert r.returncode == 1 and r.stderr.startswith('Failed to populate field')
    # refused before any DDS participant exists (this test is in the part without DDS)
    r = _ros2('topic', 'pub', '/x', 'std_msgs/msg/Float64', '{nope: 1}', '--once')
    assert r.returncode == 1 and r.stderr.startswith('Failed to populate field')


def test_a_value_outside_its_field_or_parameter_type_is_refused_in_one_line():
    # Jazzy's rosidl checks no range unless ROS_PYTHON_CHECK_FIELDS=1: 300 went out as an
    # int8, 2**70 failed inside publish with a SystemError
    env = {k: v for k, v in os.environ.items() if k != 'ROS_PYTHON_CHECK_FIELDS'}
    for msg_type, values, limit in (
            ('std_msgs/msg/Int8', '{data: 300}', '[-128, 127]'),
            ('std_msgs/msg/UInt8', '{data: -1}', '[0, 255]'),
            ('std_msgs/msg/Int64', '{data: 99999999999999999999999}',
             '[-9223372036854775808, 9223372036854775807]'),
            ('geometry_msgs/msg/WrenchStamped', '{header: {stamp: {sec: 4294967296}}}',
             '[-2147483648, 2147483647]')):
        r = _ros2('topic', 'pub', '/x', msg_type, values, '--once', env=env)
        assert r.returncode == 1, (msg_type, r)
        assert r.stderr.startswith('Failed to populate field') and limit in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    from caster_bench.ros2cli.common import CommandError
    from caster_bench.ros2cli.param import parameter_value
    assert parameter_value('noise_seed', str(2**63 - 1)).integer_value == 2**63 - 1
    for text in (str(2**63), str(-2**63 - 1), f'[1, {2**70}]'):
        with pytest.raises(CommandError, match=rf'noise_seed={re.escape(text)} does not fit '
                                               'a 64-bit integer parameter'):
            parameter_value('noise_seed', text)


def test_interface_show_expands_nested_types_with_tabs():
    out = _stdout_of('interface', 'show', 'geometry_msgs/msg/WrenchStamped', '--no-comments')
    assert out.startswith('std_msgs/Header header\n\tbuiltin_interfaces/Time stamp\n'
                          '\t\tint32 sec\n\t\tuint32 nanosec\n\tstring frame_id\n'
                          'Wrench wrench\n\tVector3  force\n\t\tfloat64 x\n')


def test_ros2_run_replaces_itself_by_the_executable():
    assert 'usage: caster-bench' in _stdout_of('run', 'caster_bench', 'caster-bench', '--help')


def _fake_install(root, name: str) -> str:
    """Make a ROS 2 prefix with a bin/ros2 that says who it is."""
    prefix = root / name
    (prefix / 'bin').mkdir(parents=True)
    exe = prefix / 'bin' / 'ros2'
    exe.write_text(f'#!/bin/sh\necho "native {name}: $*"\n')
    exe.chmod(exe.stat().st_mode | stat.S_IEXEC)
    return str(prefix)


def test_a_sourced_ros_installation_wins(tmp_path):
    sourced = _fake_install(tmp_path, 'sourced')
    stray = _fake_install(tmp_path, 'stray')
    env = dict(os.environ)
    env['PATH'] = os.pathsep.join([env['PATH'], os.path.join(stray, 'bin'),
                                   os.path.join(sourced, 'bin')])
    # a ros2 on PATH whose installation is not sourced: this one runs
    assert 'native' not in _stdout_of('pkg', 'prefix', 'caster_sim', env=env)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([env['AMENT_PREFIX_PATH'], sourced])
    r = _ros2('topic', 'list', '-t', env=env)
    assert (r.returncode, r.stdout) == (0, 'native sourced: topic list -t\n')
    assert 'native' not in _stdout_of('pkg', 'prefix', 'caster_sim',
                                      env=dict(env, CASTER_BENCH_ROS2='shim'))
    assert native.choose({'PATH': '', 'CASTER_BENCH_ROS2': 'native'})[1]
    assert native.choose({'CASTER_BENCH_ROS2': 'bogus'})[1]


def test_launch_shows_the_arguments_and_refuses_bad_ones():
    out = _stdout_of('launch', 'caster_bench', 'bench.launch.py', '--show-args')
    assert out.startswith("Arguments (pass arguments as '<name>:=<value>'):\n\n"
                          "    'case':\n        Table II case preset (1 to 7)\n"
                          "        (default: '1')\n")
    r = _ros2('launch', 'caster_bench', 'bench.launch.py', 'case:=9')
    assert r.returncode == 1
    assert '[ERROR] [launch]: Caught exception in launch (see debug for traceback): case=9' \
        in r.stdout
    # refused before any node starts: a damper refusing its gain at start left the bench
    # running without it, its simulator waiting for the damper's torque (frozen)
    for arg, needle in (('damper_gain:=-1', 'damper_gain:=-1: gain=-1 N*m*s/rad is outside'),
                        ('speed:=x', 'speed:=x: not a number')):
        r = _ros2('launch', 'caster_bench', 'bench.launch.py', arg)
        assert r.returncode == 1 and needle in r.stdout, (arg, r)
        assert 'process started' not in r.stdout
    r = _ros2('launch', 'caster_bench', 'bench.launch.py', 'case=1')
    assert r.returncode == 1 and "malformed launch argument 'case=1'" in r.stderr
    r = _ros2('launch', 'caster_bench', 'none.launch.py')
    assert r.returncode == 1 and "file 'none.launch.py' was not found" in r.stderr


def test_launch_refuses_what_its_subset_lacks(tmp_path):
    f = tmp_path / 'x.launch.py'
    f.write_text('from launch.actions import IncludeLaunchDescription\n'
                 'def generate_launch_description():\n    return None\n')
    r = _ros2('launch', str(f))
    assert r.returncode == 2
    assert r.stderr.startswith('ros2 launch: launch.actions.IncludeLaunchDescription (needed')
    assert 'is not provided' in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bag_info_prints_rosbag2s_layout(tmp_path):
    from tests.bag._helpers import write_bag
    write_bag(tmp_path / 'b', n_imu=100)
    r = _ros2('bag', 'info', str(tmp_path / 'b'))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.split('\n')
    assert lines[0] == '' and lines[1] == 'Files:             b_0.mcap'
    assert lines[3] == 'Storage id:        mcap'
    assert lines[5] == 'Duration:          0.099000000s'
    assert 'Topic information: Topic: /caster/imu | Type: sensor_msgs/msg/Imu | Count: 100 | ' \
        'Serialization Format: cdr' in r.stdout
    assert r.stdout.endswith('Service:           0\nService information: \n')
    r = _ros2('bag', 'info', str(tmp_path / 'b'), '-t')
    assert r.stdout.split() == ['/caster/imu', '/pendulum/hit']
    r = _ros2('bag', 'info', str(tmp_path / 'none'))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_bag_record_maps_rosbag2_options_onto_the_recorder():
    from caster_bench.ros2cli.bag import recorder_command
    from caster_bench.ros2cli.main import build_parser
    args = build_parser().parse_args(['bag', 'record', 'chatter', '/caster/imu', '-o',
                                      '/tmp/x/run', '-d', '5', '--use-sim-time'])
    cmd = recorder_command(args)
    assert cmd[0].endswith('/lib/caster_bench/recorder_node')
    assert "topics:=['/chatter','/caster/imu']" in cmd and '__node:=rosbag2_recorder' in cmd
    assert 'output_dir:=/tmp/x' in cmd and 'bag_name:=run' in cmd
    assert 'max_bag_duration:=5.0' in cmd and 'use_sim_time:=true' in cmd
    assert sys.executable
