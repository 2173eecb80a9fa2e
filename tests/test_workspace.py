"""The colcon workspace is installed the way ROS tools expect it.

Run after `source .venv/bin/activate && source ros2_ws/install/setup.bash` (scripts/test.sh
does both). No ros2cli here, so `ros2 run PKG EXE` is reproduced with what it does:
<get_package_prefix(PKG)>/lib/PKG/EXE, an executable file.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

EXECUTABLES = [
    ('caster_sim', 'sim_node'),
    ('caster_sim', 'swivel_rig_node'),
    ('caster_bench', 'treadmill_node'),
    ('caster_bench', 'pendulum_node'),
    ('caster_bench', 'detector_node'),
    ('caster_bench', 'recorder_node'),
    ('caster_bench', 'caster-bench'),
]


def ros2_run_path(pkg, exe):
    return Path(get_package_prefix(pkg)) / 'lib' / pkg / exe


@pytest.mark.parametrize(('pkg', 'exe'), EXECUTABLES, ids=[f'{p}/{e}' for p, e in EXECUTABLES])
def test_executable_resolves_like_ros2_run(pkg, exe):
    path = ros2_run_path(pkg, exe)
    assert path.is_file(), f'{path} missing: `ros2 run {pkg} {exe}` would fail'
    assert os.access(path, os.X_OK), f'{path} is not executable'
    # The console script must run with the venv's interpreter (the one with the ROS wheels).
    # (setuptools writes a `#!/bin/sh` exec trampoline instead when that path is very long.)
    shebang = path.read_text().splitlines()[0]
    assert shebang.startswith('#!'), shebang
    if 'python' in shebang:
        interpreter = Path(shebang[2:].split()[0])
        assert interpreter.parent == Path(sys.prefix) / 'bin', \
            f'{path} runs {interpreter}, not the python of {sys.prefix}'
        assert os.access(interpreter, os.X_OK), shebang


def test_caster_bench_on_path_runs_the_ros2_run_executable():
    on_path = shutil.which('caster-bench')
    assert on_path, 'caster-bench not on PATH: was ros2_ws/install/setup.bash sourced?'
    assert Path(on_path).parent == Path(get_package_prefix('caster_bench')) / 'bin'
    # The bin/ wrapper hands over to lib/caster_bench/caster-bench: same exit code, same output.
    args = ['--help']
    via_path = subprocess.run([on_path, *args], capture_output=True, text=True, timeout=120)
    direct = subprocess.run([str(ros2_run_path('caster_bench', 'caster-bench')), *args],
                            capture_output=True, text=True, timeout=120)
    assert (via_path.returncode, via_path.stdout, via_path.stderr) == \
        (direct.returncode, direct.stdout, direct.stderr)


def test_config_yaml_installed_in_share(repo_root):
    installed = Path(get_package_share_directory('caster_sim')) / 'config'
    assert installed.is_dir(), f'{installed} missing'
    for source in sorted((repo_root / 'config').glob('*.yaml')):
        target = installed / source.name
        assert target.is_file(), f'{source.name} not installed: rerun ./scripts/setup.sh'
        assert target.read_bytes() == source.read_bytes(), \
            f'{target} is stale: rerun ./scripts/setup.sh'


def test_message_packages_of_the_wheels_are_in_the_ament_index():
    # Needs the venv prefix on AMENT_PREFIX_PATH (added to .venv/bin/activate by setup.sh).
    for pkg in ('rclpy', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs', 'rosgraph_msgs'):
        assert Path(get_package_prefix(pkg)).resolve() == Path(sys.prefix).resolve(), pkg


def test_dds_isolation(ros_env, ros_domain_id):
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 100
    assert int(os.environ['ROS_DOMAIN_ID']) == ros_domain_id
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env['PYTHONUNBUFFERED'] == '1'


def test_rclpy_context_uses_the_reserved_domain(ros_domain_id):
    from rclpy.context import Context
    import rclpy

    context = Context()
    rclpy.init(context=context)
    try:
        assert context.get_domain_id() == ros_domain_id
    finally:
        rclpy.shutdown(context=context)


def test_stale_shared_memory_ports_of_the_domain_are_removed_at_start():
    # a dead participant's port files of a domain (here 230, which no run reserves: the
    # coordinator gives 1 to 100) go; one a process holds open, and another domain's, stay
    import conftest
    low = 7400 + 250 * 230
    dead = [f'fastrtps_port{low + 11}', f'fastrtps_port{low + 11}_el',
            f'sem.fastrtps_port{low + 11}_mutex']
    held, other = f'fastrtps_port{low + 13}', f'fastrtps_port{low - 1}'
    for name in dead + [held, other]:
        open(f'/dev/shm/{name}', 'w').close()
    try:
        with open(f'/dev/shm/{held}'):
            conftest._remove_stale_shm_ports(230)
            left = set(os.listdir('/dev/shm'))
        assert not left & set(dead), left & set(dead)
        assert {held, other} <= left
    finally:
        for name in dead + [held, other]:
            if os.path.exists(f'/dev/shm/{name}'):
                os.unlink(f'/dev/shm/{name}')
