"""Bad parameters of the nodes: one line naming the value and the limit, exit 2, nothing written.

Each executable is started as `ros2 run` starts it, with a bad `--ros-args -p` value or a
parameter file that is not YAML, in the scratch folder of tests/cli/_hostile.py.
"""

from __future__ import annotations

import subprocess

import pytest

from tests.cli._hostile import fill, snapshot
from tests.integration._executables import executable


# (package, executable, --ros-args, what the one line must name: value and limit)
NODE_ROWS = [
    ('caster_sim', 'sim_node', ['-p', 'm_C:=-1.0'], ('-1.0', '100.0')),
    ('caster_sim', 'sim_node', ['-p', 'real_time_factor:=.nan'], ('nan', '100.0')),
    ('caster_sim', 'sim_node', ['--params-file', '{badparams}'], ('-1.0', '100.0')),
    ('caster_bench', 'treadmill_node', ['-p', 'speed:=99.0'], ('99.0', '15.0')),
    ('caster_bench', 'pendulum_node', ['-p', 'peak_force:=.nan'], ('nan', '10000.0')),
    ('caster_bench', 'detector_node', ['-p', 'window:=-1.0'], ('-1.0', '10.0')),
    ('caster_bench', 'detector_node', ['-p', 'threshold:=abc'],
     ("threshold='abc'", 'double in (0, 10000]')),
    ('caster_bench', 'recorder_node', ['-p', 'flush_period:=0.0'], ('0.0', '0.01')),
    ('caster_bench', 'recorder_node', ['-p', 'flush_period:=.nan'], ('nan', '0.01')),
    ('caster_bench', 'recorder_node', ['-p', 'queue_depth:=0'], ('0', 'Min: 1')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:={file}'],
     ("'{file}'", 'not a directory')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:={ro}'], ("'{ro}'", 'not writable')),
    ('caster_bench', 'recorder_node', ['-p', 'output_dir:=.', '-p', 'bag_name:={dir}'],
     ('{dir}', 'never overwritten')),
]
NODE_ROWS += [
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{heavy}'],
     ("m_C='heavy'", 'double in (0, 100] kg')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{null}'],
     ("m_C='null'", 'double')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file', '{list}'],
     ('m_C=[1, 2]', 'double')),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '--params-file',
                                '{misspelt}'], ('m_c=1.0', "did you mean 'm_C'")),
    ('caster_sim', 'sim_node', ['--params-file', '{defaults}', '-p', 'm_C:=heavy'],
     ("-p: m_C='heavy'", 'double')),
    ('caster_sim', 'sim_node', ['-p', 'case:=1.5'], ('case=1.5', 'int in [1, 7]')),
    ('caster_bench', 'treadmill_node', ['--params-file', '{ownsection}'],
     ('spead=1.0', "not a parameter of /treadmill; did you mean 'speed'")),
    ('caster_bench', 'pendulum_node', ['-p', 'direction:=up'], ("direction='up'", 'int')),
    ('caster_bench', 'recorder_node', ['-p', 'topics:=7'], ('topics=7', 'string[]')),
]


@pytest.mark.parametrize('package,name', [('caster_sim', 'sim_node'),
                                          ('caster_bench', 'recorder_node')])
def test_node_garbage_params_file_one_line_exit_2(ros_env, tmp_path, package, name):
    garbage = tmp_path / 'garbage.yaml'
    garbage.write_text('/**: [ros__parameters\n')
    r = subprocess.run([executable(package, name), '--ros-args', '--params-file',
                        str(garbage)], env=ros_env, capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode == 2 and 'Traceback' not in out, out
    assert [line for line in out.splitlines() if line.strip()] == [out.strip()], out
    assert ': invalid arguments: ' in out and str(garbage) in out, out
    assert sorted(p.name for p in tmp_path.iterdir()) == ['garbage.yaml']


@pytest.mark.parametrize('package, name, ros_args, named', NODE_ROWS,
                         ids=[f'{n}:{" ".join(a)}' for _, n, a, _ in NODE_ROWS])
def test_node_bad_parameter_one_line_exit_2(scratch, ros_env, package, name, ros_args, named):
    root, places = scratch
    args = [fill(a, places) for a in ros_args]
    before = snapshot(root)
    r = subprocess.run([executable(package, name), '--ros-args', *args], cwd=root,
                       env=ros_env, capture_output=True, text=True, timeout=60)
    out = r.stdout + r.stderr
    lines = [line for line in out.splitlines() if line.strip()]
    assert r.returncode == 2, (r.returncode, out)
    assert 'Traceback' not in out, out
    assert len(lines) == 1, out
    for text in named:
        assert fill(text, places) in lines[0], lines[0]
    assert snapshot(root) == before
