"""Repository-wide pytest setup: DDS isolation of every test run.

This file sits at the pytest rootdir, so it applies to every test directory of the repo
(tests/, src/caster_sim/test, src/caster_bench/test). tests/conftest.py adds helpers for the
cross-package tests only.

At session start a free ROS_DOMAIN_ID is reserved with domain_coordinator (it holds a local
TCP port 32768+id for as long as the run lasts, so two concurrent runs on one machine never
pick the same id), and ROS_DOMAIN_ID plus ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST are put into
os.environ before any test module (and so rclpy) is imported: nodes in this run, and every
subprocess started with its environment, only discover each other.
"""

import os
import re
import resource
import time

from domain_coordinator import domain_id  # pure Python; does not import rclpy
import pytest

_reservation = None  # the entered domain_id() context manager, released at session end


def pytest_configure(config):
    """Reserve a free ROS_DOMAIN_ID and keep discovery on localhost, before any test imports."""
    global _reservation
    config.addinivalue_line(
        'markers', 'heavy: a test (or module) whose group costs a minute or more of a worker: '
        'its group is scheduled first (conftest.py, docs/install.md)')
    if _reservation is not None:  # configured twice (e.g. pytester): keep the first id
        return
    reservation = domain_id()
    domain = reservation.__enter__()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    _reservation = reservation
    _remove_stale_shm_ports(domain)
    # Jazzy's way to keep discovery on this host; ROS_LOCALHOST_ONLY is deprecated and
    # ROS_STATIC_PEERS would add remote peers, so neither may leak in from the shell.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)


# a port's files: fastrtps_port<N>, its lock fastrtps_port<N>_el, sem.fastrtps_port<N>_mutex
_SHM_PORT = re.compile(r'(?:sem\.)?(fastrtps_port(\d+))(?:_el|_mutex)?')


def _remove_stale_shm_ports(domain: int) -> None:
    """Remove the Fast DDS shared-memory port files of ``domain`` that no process uses.

    The tests SIGKILL nodes; a killed participant leaves its port files in /dev/shm
    (``fastrtps_port<N>``, its ``_el`` lock and ``sem.fastrtps_port<N>_mutex``), and a
    participant of a later run that gets the same port number (the same domain and
    participant id) could then hear nothing of its peers: a fresh-clone run beside 314
    such files failed 10 DDS tests that way, the same commit passed them once they were
    gone. The ports of a domain are 7400 + 250 domain + 0..249 (Fast DDS's defaults); the
    domain was free (domain_coordinator), so a file of it that no process maps or holds
    open is a dead one's. What ``fastdds shm clean`` does, for this domain only.
    """
    shm = '/dev/shm'
    if not os.path.isdir(shm):
        return
    low = 7400 + 250 * domain
    mine = {}                    # file name -> its port's name
    for name in os.listdir(shm):
        m = _SHM_PORT.fullmatch(name)
        if m and low <= int(m.group(2)) < low + 250:
            mine[name] = m.group(1)
    if not mine:
        return
    used = set()
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/maps') as f:
                used.update(line.rsplit('/', 1)[1].split()[0] for line in f if shm in line)
            for fd in os.listdir(f'/proc/{pid}/fd'):
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
                if target.startswith(shm + '/'):
                    used.add(target[len(shm) + 1:])
        except OSError:
            continue
    busy = {stem for name, stem in mine.items() if name in used}
    for name, stem in mine.items():
        if stem not in busy:
            try:
                os.unlink(os.path.join(shm, name))
            except OSError:
                pass


def pytest_unconfigure(config):
    """Release the ROS_DOMAIN_ID reserved at session start."""
    global _reservation
    if _reservation is not None:
        _reservation.__exit__(None, None, None)
        _reservation = None


def pytest_addoption(parser):
    """Add --bench-part: run the tests that use DDS, or those that do not, or all."""
    parser.addoption(
        '--bench-part', choices=('all', 'local', 'dds'), default='all',
        help='dds: only the tests that use DDS (ros_env, rclpy, the node harness); local: '
             'only the others (scripts/test.sh spreads them over the cores); all (default)')


# what a test module imports from these starts nodes or DDS participants
DDS_MODULES = ('rclpy', 'tests.integration._harness', 'caster_bench.bench.')


def uses_dds(item) -> bool:
    """Say whether a test starts DDS participants (nodes, rclpy contexts, the harness)."""
    if 'ros_env' in item.fixturenames or 'ros_domain_id' in item.fixturenames:
        return True
    module = getattr(item, 'module', None)
    for value in vars(module).values() if module is not None else ():
        name = getattr(value, '__module__', None) or getattr(value, '__name__', '')
        if isinstance(name, str) and name.startswith(DDS_MODULES):
            return True
    return False


def work_group(item) -> str:
    """Return the group of tests that one xdist worker runs together (``--dist loadgroup``).

    A test's own ``pytest.mark.xdist_group(name)``; else, in a module that sets
    ``xdist_group_by = ('param', ...)``, its module and the values of those parameters it
    has (the tests of one case, say, which share that case's cached reference); else its
    module: the tests of a module share its fixtures and caches (a bench, a reference
    solution), which another worker would have to build again.
    """
    mark = item.get_closest_marker('xdist_group')
    if mark is not None:
        return str(mark.args[0] if mark.args else mark.kwargs.get('name', 'default'))
    module = item.nodeid.split('::', 1)[0]
    params = getattr(getattr(item, 'callspec', None), 'params', {})
    by = [f'{name}={params[name]}' for name in getattr(item.module, 'xdist_group_by', ())
          if name in params] if getattr(item, 'module', None) is not None else []
    return f'{module}[{",".join(by)}]' if by else module


@pytest.hookimpl(tryfirst=True)   # before xdist's worker reads the groups
def pytest_collection_modifyitems(config, items):
    """Keep the tests of --bench-part only; group them for the workers, heavy groups first.

    The DDS tests start nodes, the others must not (they run beside each other); see
    docs/install.md for which part a test belongs to. Every test is put in its
    :func:`work_group`, and the groups holding a ``heavy`` test come first, so that the
    longest work starts at once and no long group is left for the end while the other
    workers idle (scripts/test.sh runs ``--dist loadgroup --no-loadscope-reorder``).
    """
    part = config.getoption('--bench-part')
    if part != 'all':
        keep = [item for item in items if uses_dds(item) == (part == 'dds')]
        if len(keep) < len(items):
            config.hook.pytest_deselected(items=[i for i in items if i not in keep])
            items[:] = keep
    groups = {}
    for item in items:
        group = work_group(item)
        if item.get_closest_marker('xdist_group') is None:
            item.add_marker(pytest.mark.xdist_group(group))
        groups.setdefault(group, []).append(item)
    heavy = [g for g, members in groups.items()
             if any(i.get_closest_marker('heavy') for i in members)]
    light = [g for g in groups if g not in heavy]
    items[:] = [i for g in heavy + light for i in groups[g]]


def pytest_collection_finish(session):
    """Refuse to run when ``--dist loadgroup`` did not group the tests (an xdist worker).

    xdist marks each test's node id with its group (``...@group``); a pytest that keeps node
    ids elsewhere (9.2) leaves them unmarked, and the groups' tests then run on any worker,
    apart from their module's fixtures and the earlier tests whose output they read.
    """
    config = session.config
    if not hasattr(config, 'workerinput') or not getattr(config.option, 'loadgroup', False):
        return
    ungrouped = [i.nodeid for i in session.items if '@' not in i.nodeid]
    if ungrouped:
        raise pytest.UsageError(
            f'--dist loadgroup did not group {len(ungrouped)} tests (first: {ungrouped[0]}): '
            f'pytest {pytest.__version__} with this pytest-xdist; see requirements.txt')


def pytest_report_header(config):
    """Return the header line of the run: its ROS_DOMAIN_ID and discovery range."""
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.fixture(scope='session')
def ros_domain_id():
    """Return the ROS_DOMAIN_ID reserved for this test run (int)."""
    return int(os.environ['ROS_DOMAIN_ID'])


def _child_env() -> dict:
    env = os.environ.copy()
    env['ROS_DOMAIN_ID'] = os.environ['ROS_DOMAIN_ID']
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture
def ros_env():
    """Environment for subprocesses (nodes, CLI runs): a fresh copy of os.environ per test.

    It carries this run's ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and
    PYTHONUNBUFFERED=1 so a child's output arrives line by line (and is not lost if it is
    killed). Use as ``subprocess.Popen(cmd, env=ros_env)``; mutating it is fine. A test
    that uses it is a DDS test (``--bench-part dds``).
    """
    return _child_env()


@pytest.fixture
def cli_env():
    """Return the environment of ``ros_env``, for command lines that start no node.

    A test that uses it (and no DDS fixture or import) runs in the local part, beside the
    physics: a command refused before it starts anything (bad input) costs a process
    start-up, not a bench.
    """
    return _child_env()


def _descendants_cpu_s() -> float:
    """CPU seconds of the live descendants of this process, with what they have waited for.

    Pool workers (multiprocessing's forkserver, dask) are children of a child: this
    process waits for them only at the end, if at all.
    """
    parent, times = {}, {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        pid = int(entry)
        parent[pid] = int(fields[1])
        times[pid] = sum(int(x) for x in fields[11:15])   # utime stime cutime cstime
    mine, todo = set(), [os.getpid()]
    children = {}
    for pid, ppid in parent.items():
        children.setdefault(ppid, []).append(pid)
    while todo:
        for child in children.get(todo.pop(), ()):
            mine.add(child)
            todo.append(child)
    return sum(times[p] for p in mine) / os.sysconf('SC_CLK_TCK')


def _cpu_s() -> float:
    """CPU seconds of this process, of the children it waited for and of its live tree."""
    own, children = (resource.getrusage(who)
                     for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return (own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
            + _descendants_cpu_s())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With CASTER_BENCH_TEST_CPU=FILE, append each test's CPU and wall seconds to FILE.

    CPU counts the test process and every process it started (the nodes, the command lines,
    pool workers), setup and teardown included: what a test costs the machine, whatever
    else runs beside it, where its wall time says little on a busy machine
    (docs/install.md, "What a test may cost"). One tab-separated line per test: node id,
    CPU s, wall s.
    """
    path = os.environ.get('CASTER_BENCH_TEST_CPU')
    if not path:
        yield
        return
    cpu, wall = _cpu_s(), time.monotonic()
    yield
    with open(path, 'a') as f:
        f.write(f'{item.nodeid}\t{_cpu_s() - cpu:.2f}\t{time.monotonic() - wall:.2f}\n')


_stale_checked_for: list = [None]   # the module whose start last removed stale ports


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Remove this domain's stale shared-memory ports before each module's first test.

    A module that SIGKILLs nodes leaves their ports behind for the next module of this
    worker (same domain): see _remove_stale_shm_ports. The modules before have stopped
    their nodes by now; a process still holding a port keeps it.
    """
    module = item.nodeid.split('::', 1)[0]
    if module != _stale_checked_for[0]:
        _stale_checked_for[0] = module
        _remove_stale_shm_ports(int(os.environ['ROS_DOMAIN_ID']))
