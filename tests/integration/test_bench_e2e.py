"""The whole bench end to end: `caster-bench run` with all four real nodes on real DDS.

The bench is started the way a user starts it (``caster-bench run``, resolved on PATH from
the colcon install) and driven from outside through its public interfaces only, with
:class:`caster_bench.bench.client.BenchClient`: the roller speed by a parameter call on
/treadmill, the pendulum by a call of /pendulum/fire, the verdicts from /shimmy_detector's
/diagnostics and /shimmy/detected. Case 1 (Table II) has its occurrence speed near 0.71 m/s
in this model: 0.3 m/s is well below it (the vibration decays at once), 3.0 m/s well above
it (shimmy, flagged ten simulated seconds after the hit).

Also here: `caster-bench run` starts exactly the executables, node names and parameter
files of the shared bench definition, and launch/bench.launch.py is built from that same
definition (checked on its syntax tree: launch is not installable here).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess

from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from caster_bench.bench.client import BenchClient
from caster_bench.bench.definition import BENCH_NODES, RECORDER, bench_nodes
from caster_bench.bench.processes import command_line, config_dir
from tests.integration._harness import RosHelper, wait_until, tracebacks

# scheduled first (conftest.py): a group of a minute or more
pytestmark = pytest.mark.heavy

# The real-time factor. On this 2-core machine the bench alone kept up to 10 with no lost
# Imu sample while the load average was ~2.5, but with more work running (load ~4-6) 8 lost
# a few samples and 4 lost a couple now and then; 3 keeps a margin. CASTER_BENCH_TEST_RTF
# overrides it (e.g. on a quiet or bigger machine).
RTF = float(os.environ.get('CASTER_BENCH_TEST_RTF', '3.0'))
# Simulated seconds between the fire call and the hit. The contract's default (0.1 s) is
# three of the simulator's 30 ms chunks at this factor; on a loaded machine a stalled
# simulator can overtake that (it then applies the hit late and says so): 0.5 s of margin.
LEAD_S = 0.5
BELOW, ABOVE = 0.3, 3.0          # m/s, case 1: occurrence speed ~0.71 m/s
SAMPLE_S = 1e-3
READY_S = 120.0                  # wall seconds for four processes to come up on a busy box


def children(pid: int) -> dict[int, list[str]]:
    """Return pid -> argv of the direct children of ``pid`` (from /proc)."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out[int(entry.name)] = (entry / 'cmdline').read_bytes().decode().split('\0')[:-1]
        except (OSError, IndexError, ValueError):
            continue
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def start_run(ros_env, *args: str) -> subprocess.Popen:
    return subprocess.Popen(['caster-bench', 'run', *args], env=ros_env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)


def finish(proc: subprocess.Popen, sig: int | None, timeout: float = 60.0) -> tuple[int, str]:
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        raise AssertionError(f'caster-bench run did not stop within {timeout} s:\n{out}')
    return proc.returncode, out


def test_case1_no_shimmy_below_and_shimmy_above_the_occurrence_speed(ros_env, tmp_path):
    run = start_run(ros_env, '--case', '1', '--real-time-factor', str(RTF),
                    '--log-dir', str(tmp_path), '--no-record')
    nodes = []
    try:
        with BenchClient() as bench, RosHelper('test_bench_e2e') as ros:
            sim_status = ros.record('/diagnostics', DiagnosticArray, qos=QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
            bench.wait_ready(READY_S)

            # `caster-bench run` started exactly the definition's processes
            procs = children(run.pid)
            expected = bench_nodes(1, RTF, config_dir=config_dir(), without=[RECORDER])
            assert sorted(argv[1:] for argv in procs.values()) == \
                sorted(command_line(n) for n in expected), procs
            nodes = list(procs)
            graph = {f'{ns.rstrip("/")}/{name}'
                     for name, ns in bench.node.get_node_names_and_namespaces()}
            assert {f'/{n.name}' for n in expected} <= graph, graph

            bench.set_parameters('pendulum', lead_time=LEAD_S)

            # well below the occurrence speed: the vibration decays, verdict at once
            bench.set_speed(BELOW)
            assert bench.wait_speed_settled(BELOW, tol=1e-9, timeout=30) == BELOW
            t1 = bench.fire()
            v1 = bench.wait_verdict(t1, timeout=30)
            assert not v1.shimmy and v1.state == 'decayed', v1
            assert 0.2 <= v1.delay < 2.0, v1
            assert v1.roller_speed == BELOW, v1

            # a second fire while the pendulum swings is refused, from the command line too
            # (a long swing: the CLI takes longer to start than 3 s of simulated time here)
            bench.set_parameters('pendulum', rearm_time=1000.0)
            fire = subprocess.run(['caster-bench', 'fire', '--timeout', '30'], env=ros_env,
                                  capture_output=True, text=True, timeout=90)
            assert fire.returncode == 1, fire.stdout + fire.stderr
            assert 'refused' in fire.stdout, fire.stdout
            assert f'can fire again at t={t1 + 1000.0:.6f} s' in fire.stdout, fire.stdout
            bench.set_parameters('pendulum', rearm_time=3.0)

            # well above: shimmy, flagged ten simulated seconds after the hit
            bench.set_speed(ABOVE)
            assert bench.wait_speed_settled(ABOVE, tol=1e-9, timeout=30) == ABOVE
            bench.wait_sim_time(t1 + 3.0 + 0.05, timeout=30)          # rearm_time
            t2 = bench.fire()
            v2 = bench.wait_verdict(t2, timeout=10.0 / RTF * 4 + 30)
            assert v2.shimmy and v2.state == 'shimmy', v2
            assert 10.0 - 1e-9 <= v2.delay <= 10.0 + 1.5 * SAMPLE_S, v2
            assert v2.amplitude > 10.0 and math.isfinite(v2.frequency), v2
            assert v2.roller_speed == ABOVE, v2
            assert v2.imu_lost == 0, f'the detector lost Imu samples at RTF {RTF}: {v2}\n' + \
                '\n'.join(line for line in (tmp_path / 'shimmy_detector.log').read_text()
                          .splitlines() if 'lost' in line)
            # the Bool comes on its own topic, a moment after /shimmy/verdict
            wait_until(lambda: len(bench.detected) >= 2, 10, 'two /shimmy/detected')
            assert bench.detected == [False, True]

            # the simulator applied both hits at their announced time
            def sim_values():
                for msg in reversed(sim_status.messages()):
                    for st in msg.status:
                        if st.name == 'caster_sim':
                            return {kv.key: kv.value for kv in st.values}
            sim = wait_until(sim_values, 10, 'a /diagnostics status of /caster_sim')
            assert sim['late_hits'] == '0', sim
    finally:
        rc, out = finish(run, signal.SIGINT)
    assert rc == 0, out
    assert 'no shimmy' in out and 'SHIMMY' in out, out   # the verdicts, printed
    assert 'SIGINT: stopping the bench' in out, out
    assert not tracebacks(out), out
    assert not [p for p in nodes if alive(p)], f'nodes left running: {nodes}\n{out}'
    for name in ('pendulum', 'shimmy_detector'):
        log = (tmp_path / f'{name}.log').read_text()
        assert not tracebacks(log), log


def test_run_scenario_ends_by_itself_and_prints_the_verdict(ros_env, tmp_path):
    run = start_run(ros_env, '--case', '1', '--speed', str(BELOW), '--real-time-factor',
                    str(RTF), '--fire-at', '1.5', '--duration', '3.5', '--bag-dir',
                    str(tmp_path))
    rc, out = finish(run, None, timeout=READY_S + 60)
    assert rc == 0, out
    assert 'treadmill speed set to 0.3 m/s' in out, out
    assert 'fired at t=' in out, out
    assert 'verdict: hit at t=' in out and 'no shimmy' in out, out
    assert 'scenario over at t=' in out, out
    stopped = re.search(r'stopped (.*)', out).group(1)
    assert sorted(re.findall(r'/(\w+) \(', stopped)) == sorted(n.name for n in BENCH_NODES)
    assert '/pendulum (0)' in stopped and '/shimmy_detector (0)' in stopped, out
    # recorded by default, and the run says where
    bag = re.search(r'bag: (\S+)', out).group(1)
    assert Path(bag).parent == tmp_path and (Path(bag) / 'metadata.yaml').is_file(), out


def test_run_stops_every_node_on_sigterm(ros_env, tmp_path):
    run = start_run(ros_env, '--real-time-factor', str(RTF), '--bag-dir', str(tmp_path))
    try:
        wait_until(lambda: len(children(run.pid)) == len(BENCH_NODES), READY_S,
                   'the bench processes')
        nodes = list(children(run.pid))
        with BenchClient() as bench:
            bench.wait_ready(READY_S)
    finally:
        rc, out = finish(run, signal.SIGTERM)
    assert rc == 0, out
    assert 'SIGTERM: stopping the bench' in out, out
    assert not [p for p in nodes if alive(p)], out


def test_fire_without_a_bench_fails_with_a_message(ros_env):
    r = subprocess.run(['caster-bench', 'fire', '--timeout', '1'], env=ros_env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stdout + r.stderr
    assert 'no pendulum' in r.stdout and '/pendulum/fire' in r.stdout, r.stdout


def test_run_rejects_bad_arguments_with_the_limit(ros_env):
    for args, fragment in ((['--case', '8'], 'case=8'),
                           (['--speed', '-1'], 'speed=-1'),
                           (['--real-time-factor', '0'], 'real_time_factor=0')):
        r = subprocess.run(['caster-bench', 'run', *args], env=ros_env, capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2, r.stdout + r.stderr
        assert fragment in r.stderr, r.stderr


def test_run_bench_proves_every_sample_in_the_bag(ros_env, tmp_path):
    # The bag's end is proved by the simulator's final /clock; the detector's losses come
    # with its verdict (/shimmy/verdict), not from /diagnostics text.
    mine = tmp_path / 'mine.yaml'          # a user's file: run says it applied it, last
    mine.write_text('/**:\n  ros__parameters:\n    noise_seed: 0\n')
    r = subprocess.run(['caster-bench', 'run', '--bench', '--json', '--speed', '0.3',
                        '--duration', '4', '--fire-at', '1', '--bag-dir', str(tmp_path),
                        '--params-file', str(mine)],
                       env=ros_env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    assert out['imu_lost'] == 0 and out['imu_loss'].startswith('0 lost'), out
    assert out['detector_imu_lost'] == 0 and out['imu_in_bag'] > 3000, out
    share = Path(config_dir())
    said = [ln for ln in r.stderr.splitlines() if 'parameter files of' in ln]
    assert said == [
        'caster-bench run: parameter files of /caster_sim, /treadmill, /pendulum, '
        '/shimmy_detector (later ones win): '
        f"{share / 'defaults.yaml'}, {share / 'case1.yaml'}, {mine}"], r.stderr


# --- launch/bench.launch.py ------------------------------------------------------------------

LAUNCH_SOURCE = Path(__file__).resolve().parents[2] / 'src' / 'caster_bench' / 'launch' \
    / 'bench.launch.py'


def _calls(tree, name):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == name]


def test_launch_file_starts_what_caster_bench_run_starts():
    installed = Path(get_package_share_directory('caster_bench')) / 'launch' / \
        'bench.launch.py'
    assert installed.read_text() == LAUNCH_SOURCE.read_text(), 'rebuild: stale launch file'
    tree = ast.parse(LAUNCH_SOURCE.read_text())

    # it takes the nodes from the definition `caster-bench run` uses ...
    imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
               for a in n.names}
    assert ('caster_bench.bench.definition', 'bench_nodes') in imports
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    loops = [n for n in ast.walk(tree) if isinstance(n, ast.For)
             and isinstance(n.iter, ast.Call) and getattr(n.iter.func, 'id', '') == 'bench_nodes']
    assert len(loops) == 1, 'one loop over bench_nodes(...)'
    loop = loops[0]
    var = loop.target.id
    call = loop.iter
    assert [ast.unparse(a) for a in call.args] == ['case', 'real_time_factor']
    assert {k.arg: ast.unparse(k.value) for k in call.keywords} == {
        'config_dir': 'config_dir', 'damper': 'damper'}
    assert not {k.arg for k in call.keywords} & {'without', 'nodes'}, 'the whole bench'

    # ... with the same arguments as `caster-bench run` gives them
    declared = {c.args[0].value for c in _calls(tree, 'DeclareLaunchArgument')}
    assert {'case', 'real_time_factor', 'damper_gain'} <= declared
    assigns = {t.id: ast.unparse(n.value) for n in ast.walk(tree) if isinstance(n, ast.Assign)
               for t in n.targets if isinstance(t, ast.Name)}
    # each argument read through one checker, before any node starts
    assert assigns['text'] == 'LaunchConfiguration(name).perform(context)'
    assert assigns['case'] == "_argument(context, 'case', _whole)"
    assert assigns['real_time_factor'] == "_argument(context, 'real_time_factor', _number)"
    assert assigns['config_dir'] == \
        "os.path.join(get_package_share_directory(CONFIG_PACKAGE), 'config')"
    assert assigns['overrides'] == f'dict({var}.parameters)'
    # damper_gain:=G is caster-bench run --damper G: the damper's gain, none at 0
    assert assigns['damper_gain'] == \
        "_argument(context, 'damper_gain', lambda t: check_value('gain', t))"
    assert assigns['damper'] == "{'gain': damper_gain} if damper_gain != 0.0 else None"

    # one Node per entry: its executable, node name, parameter files and -p values
    nodes = _calls(tree, 'Node')
    assert len(nodes) == 1 and any(n is nodes[0] for n in ast.walk(loop))
    kw = {k.arg: ast.unparse(k.value) for k in nodes[0].keywords}
    assert kw['package'] == f'{var}.package'
    assert kw['executable'] == f'{var}.executable'
    assert kw['name'] == f'{var}.name'
    assert kw['parameters'] == f'[*{var}.params_files, overrides]'
    assert not _calls(tree, 'ExecuteProcess') and 'namespace' not in kw
    # the only extra value: the launch argument `speed` as the treadmill's start set point
    extra = [ast.unparse(n) for n in ast.walk(loop) if isinstance(n, ast.Subscript)
             and isinstance(n.ctx, ast.Store)]
    assert extra == ["overrides['speed']"]


def test_bench_definition_is_the_four_nodes_with_their_parameter_files():
    # The recorder comes first and the simulator waits for it and the detector.
    full = bench_nodes(3, 2.5, config_dir=config_dir(), output_dir='/tmp/x', bag_name='b')
    assert (full[0].executable, full[0].name, full[0].params_files) == (
        'recorder_node', RECORDER, ())
    assert full[0].parameters == {'output_dir': '/tmp/x', 'bag_name': 'b',
                                  'use_sim_time': False}
    assert full[1].name == 'caster_sim' and full[1].parameters['wait_for_subscribers'] == 2
    procs = bench_nodes(3, 2.5, config_dir=config_dir(), without=[RECORDER])
    assert [(p.package, p.executable, p.name) for p in procs] == [
        ('caster_sim', 'sim_node', 'caster_sim'),
        ('caster_bench', 'treadmill_node', 'treadmill'),
        ('caster_bench', 'pendulum_node', 'pendulum'),
        ('caster_bench', 'detector_node', 'shimmy_detector')]
    share = Path(get_package_share_directory('caster_sim')) / 'config'
    for p in procs:
        assert p.params_files == (str(share / 'defaults.yaml'), str(share / 'case3.yaml'))
        assert all(Path(f).is_file() for f in p.params_files)
        assert p.parameters['use_sim_time'] is (p.name != 'caster_sim')
    assert procs[0].parameters == {'case': 3, 'real_time_factor': 2.5,
                                   'wait_for_subscribers': 1, 'use_sim_time': False}
    with pytest.raises(ValueError, match='case=8'):
        bench_nodes(8, 1.0, config_dir=str(share))
    # the damper joins last, the simulator waits for its Imu reader too and gets the loop's
    damped = bench_nodes(3, 2.5, config_dir=config_dir(), without=[RECORDER],
                         damper={'gain': 0.01}, loop={'loop_delay_s': 0.002})
    assert damped[:-1] == [dataclasses.replace(p, parameters=dict(
        p.parameters, **({'wait_for_subscribers': 2, 'loop_delay_s': 0.002}
                         if p.name == 'caster_sim' else {}))) for p in procs]
    assert (damped[-1].executable, damped[-1].name) == ('swivel_damper_node', 'swivel_damper')
    assert damped[-1].parameters == {'use_sim_time': False, 'gain': 0.01}
    assert damped[-1].params_files == procs[0].params_files
    with pytest.raises(ValueError, match='gains'):
        bench_nodes(1, 1.0, config_dir=str(share), damper={'gains': 0.01})
    cmd = command_line(procs[2])
    assert cmd[0].endswith('/lib/caster_bench/pendulum_node') and os.access(cmd[0], os.X_OK)
    assert cmd[1:4] == ['--ros-args', '-r', '__node:=pendulum']
