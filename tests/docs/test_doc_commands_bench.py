"""Every command line of README.md and docs/ that starts nodes, run on real DDS.

One bench for all the commands that drive a running bench: it is started with the docs'
own ``ros2 launch caster_bench bench.launch.py ...`` line, and the docs' ``ros2 param``,
``ros2 service call``, ``ros2 topic ...``, ``caster-bench fire`` lines, the Python
snippets (BenchClient, a user's controller node) and the recorder block (``recorder_node
... bag_name:=run1``, then ``caster-bench info/analyze out/run1``) run against it in doc
order; then the launch gets Ctrl-C and every node must finish cleanly. Then the nodes the
docs start by hand (``ros2 run PKG EXE ...``) are started together and stopped with
Ctrl-C (exit 0 each), and the remaining lines that start a bench of their own
(quickstart, occurrence, run, rig ...) run one after the other, shortened by documented
options (doc_commands.SHORTER).
"""

from __future__ import annotations

import re
import signal
import subprocess
import time

import pytest

from tests.docs import _doc_runner as R
from tests.docs.doc_commands import (classify, extract, is_long_running, runnable, unit_id,
                                     units)

PLACED = [(c, classify(c)) for c in extract()]
DDS_UNITS = units(PLACED, 'dds')
READY_TIMEOUT_S = 240.0    # a first sim_node start after a fresh build compiles numba
RUN_TIMEOUT_S = 300.0
STOP_TIMEOUT_S = 30.0
LAUNCH = re.compile(r'ros2 launch caster_bench bench\.launch\.py\b.*')


def _is_bench_driver(text: str) -> bool:
    """Tell whether a command needs the bench running (it does not start one of its own)."""
    w = text.split()
    return (w[0] == 'ros2' and w[1] in ('param', 'service', 'topic', 'node')) or \
        w[:2] == ['caster-bench', 'fire']


def _session_units():
    """Return the units run on the shared bench, and the launch line that starts it."""
    launch, on_bench = None, []
    for unit in DDS_UNITS:
        c, kind = unit[0]
        text = runnable(c, kind) if c.source != 'python' else ''
        if launch is None and LAUNCH.fullmatch(text):
            launch = unit
        elif c.source == 'python' or any(_is_bench_driver(runnable(x, k)) for x, k in unit) \
                or any('bag_name:=run1' in x.text for x, _ in unit):
            on_bench.append(unit)
    return launch, on_bench


LAUNCH_UNIT, SESSION = _session_units()
AFTER_SESSION = [u for u in DDS_UNITS if u is not LAUNCH_UNIT and u not in SESSION]
NODES = [u for u in AFTER_SESSION if len(u) == 1 and u[0][0].source != 'python'
         and is_long_running(runnable(*u[0])) and not LAUNCH.fullmatch(runnable(*u[0]))]
# Further launch lines (the bench with the damper, ...): each a whole bench, one at a time
LAUNCHES = [u for u in AFTER_SESSION if len(u) == 1 and u[0][0].source != 'python'
            and LAUNCH.fullmatch(runnable(*u[0]))]
# identify reads the swivel-rig bag that the docs' rig line records: after it
OTHERS = sorted((u for u in AFTER_SESSION if u not in NODES and u not in LAUNCHES),
                key=lambda u: u[0][0].text.startswith('caster-bench identify'))
# The xdist groups (conftest.py): a worker takes a group at a time, with a scratch dir of its
# own. The session's bench, its nodes and the lines that read its bag (out/run1) share one;
# the rig line and identify (which reads the rig's bag) another; every other line is a group
# of its own, so that the long ones (quickstart, occurrence) run beside each other.
SESSION_GROUP = 'docs-bench-session'


def _group(unit) -> str:
    texts = [runnable(c, k) if c.source != 'python' else c.text for c, k in unit]
    if any('out/run1' in t for t in texts):
        return SESSION_GROUP
    if any(re.match(r'caster-bench (rig|identify)\b', t) for t in texts):
        return 'docs-bench-rig'
    return 'docs-bench-' + re.sub(r'\W+', '-', unit_id(unit)).strip('-')


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    import os
    path = R.make_scratch(tmp_path_factory.mktemp('docs_bench'))
    R.make_inputs(path, dict(os.environ))
    return path


def _stop(proc: subprocess.Popen) -> tuple[int, str]:
    """Ctrl-C (SIGINT to the group), wait; the exit code and the output."""
    if proc.poll() is None:
        import os
        os.killpg(proc.pid, signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        import os
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return -9, out
    return proc.returncode, out


def _wait_nodes(names: set[str], env: dict, scratch, timeout: float) -> set[str]:
    """Wait until ``ros2 node list`` shows every node of ``names``; those still missing."""
    deadline = time.monotonic() + timeout
    missing = set(names)
    while missing and time.monotonic() < deadline:
        r = R.run('ros2 node list', scratch, env, 60.0)
        missing -= set(r.stdout.split())
    return missing


def _run_snippet(c, scratch, env, long: bool):
    path = scratch / f'snippet_{c.line}.py'
    path.write_text(c.text + '\n')
    cmd = f'{R.python_exe()} {path}'
    if long:
        return R.start(cmd, scratch, env)
    return R.run(cmd, scratch, env, RUN_TIMEOUT_S)


@pytest.mark.heavy
@pytest.mark.xdist_group(SESSION_GROUP)
def test_a_bench_is_driven_with_the_documented_commands(scratch, ros_env):
    assert LAUNCH_UNIT is not None, 'no `ros2 launch caster_bench bench.launch.py` line'
    launch_text = runnable(*LAUNCH_UNIT[0])
    bench = R.start(launch_text, scratch, ros_env)
    try:
        from caster_bench.bench.client import BenchClient
        with BenchClient() as client:
            client.wait_ready(timeout=READY_TIMEOUT_S)
            for unit in SESSION:
                _run_on_bench(unit, scratch, ros_env, client)
    finally:
        code, out = _stop(bench)
    assert code == 0, f'$ {launch_text}\nexit {code}\n{out[-6000:]}'
    started = re.findall(r'\[INFO\] \[(\S+)\]: process started', out)
    finished = re.findall(r'\[INFO\] \[(\S+)\]: process has finished cleanly', out)
    assert len(started) == 5 and sorted(started) == sorted(finished), out[-6000:]


def _run_on_bench(unit, scratch, env, client) -> None:
    prelude: list[str] = []
    for c, kind in unit:
        if c.source == 'python':
            long = 'rclpy.spin(' in c.text
            if not long:
                r = _run_snippet(c, scratch, env, False)
                assert r.returncode == 0, R.report(f'{c.where()} python snippet', r)
                continue
            proc = _run_snippet(c, scratch, env, True)
            name = re.search(r"super\(\).__init__\('(\w+)'\)", c.text)
            if name:
                missing = _wait_nodes({'/' + name.group(1)}, env, scratch, 60.0)
                assert not missing, f'{c.where()}: the snippet node did not come up'
            code, out = _stop(proc)
            assert code == 0, f'{c.where()} python node: exit {code}\n{out[-3000:]}'
            continue
        text = runnable(c, kind)
        if text.startswith('caster-bench fire'):
            # the pendulum re-arms after each hit: fire once it is armed again
            client._wait(lambda: (s := client.pendulum_state()) is not None and s.armed,
                         60.0, 'the pendulum armed')
        if is_long_running(text):
            proc = R.start(text, scratch, env, prelude)
            _wait_recording(c, text, scratch)
            code, out = _stop(proc)
            assert code == 0, f'{c.where()}\n$ {text}\nexit {code}\n{out[-3000:]}'
            continue
        r = R.run(text, scratch, env, RUN_TIMEOUT_S, prelude)
        assert r.returncode == 0, f'{c.where()}\n' + R.report(text, r)
        if R.is_setup(c.text):
            prelude.append(c.text)


def _wait_recording(c, text: str, scratch) -> None:
    """Wait until a recorder started by ``text`` has Imu samples in its bag's metadata."""
    m = re.search(r'bag_name:=(\S+)', text)
    d = re.search(r'output_dir:=(\S+)', text)
    o = re.search(r'ros2 bag record .*(?:-o|--output) (\S+)', text)
    if m and d:
        meta = scratch / d.group(1) / m.group(1) / 'metadata.yaml'
    elif o:
        meta = scratch / o.group(1) / 'metadata.yaml'
    else:
        raise AssertionError(f'{c.where()}: `{text}` runs until Ctrl-C and no rule says when '
                             'it is up (tests/docs/test_doc_commands_bench.py)')
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if meta.exists() and re.search(r'name: /caster/imu[\s\S]*?message_count: [1-9]',
                                       meta.read_text(errors='replace')):
            return
        time.sleep(0.1)
    raise AssertionError(f'{c.where()}: no Imu in {meta} after 60 s')


@pytest.mark.xdist_group(SESSION_GROUP)
def test_the_documented_nodes_start_and_stop_cleanly(scratch, ros_env):
    procs = []
    try:
        for unit in NODES:
            c, kind = unit[0]
            procs.append((c, runnable(c, kind), R.start(runnable(c, kind), scratch, ros_env)))
        names = set()
        for c, text, _ in procs:
            m = re.search(r'__node:=(\w+)', text)
            exe = text.split()[3] if text.startswith('ros2 run') else text.split()[0]
            names.add('/' + (m.group(1) if m else _default_name(exe)))
        missing = _wait_nodes(names, ros_env, scratch, READY_TIMEOUT_S)
        assert not missing, f'nodes that did not come up: {missing}'
    finally:
        results = [(c, text, *_stop(p)) for c, text, p in procs]
    bad = [f'{c.where()} $ {text}: exit {code}\n{out[-2000:]}' for c, text, code, out in results
           if code != 0]
    assert not bad, '\n'.join(bad)


@pytest.mark.parametrize('unit', LAUNCHES, ids=[unit_id(u) for u in LAUNCHES])
def test_a_documented_launch_starts_its_nodes_and_stops_cleanly(unit, scratch, ros_env):
    text = runnable(*unit[0])
    names = {'/caster_sim', '/treadmill', '/pendulum', '/shimmy_detector'}
    if re.search(r'damper_gain:=(?!0(\.0*)?\b)', text):
        names.add('/swivel_damper')
    bench = R.start(text, scratch, ros_env)
    try:
        missing = _wait_nodes(names, ros_env, scratch, READY_TIMEOUT_S)
    finally:
        code, out = _stop(bench)
    assert not missing, f'{unit[0][0].where()} $ {text}: nodes that did not come up: {missing}'
    assert code == 0, f'{unit[0][0].where()} $ {text}\nexit {code}\n{out[-6000:]}'
    started = re.findall(r'\[INFO\] \[(\S+)\]: process started', out)
    finished = re.findall(r'\[INFO\] \[(\S+)\]: process has finished cleanly', out)
    assert started and sorted(started) == sorted(finished), out[-6000:]


def _default_name(executable: str) -> str:
    import os
    from caster_sim.ros import contract as k
    names = {'sim_node': k.SIM_NODE, 'treadmill_node': k.TREADMILL_NODE,
             'pendulum_node': k.PENDULUM_NODE, 'detector_node': k.DETECTOR_NODE,
             'recorder_node': k.RECORDER_NODE, 'swivel_rig_node': k.RIG_NODE,
             'swivel_damper_node': 'swivel_damper'}
    return names[os.path.basename(executable)]


@pytest.mark.parametrize('unit', [pytest.param(u, marks=pytest.mark.xdist_group(_group(u)))
                                  for u in OTHERS], ids=[unit_id(u) for u in OTHERS])
def test_documented_bench_command_runs(unit, scratch, ros_env):
    R.run_unit(unit, scratch, ros_env, RUN_TIMEOUT_S)
