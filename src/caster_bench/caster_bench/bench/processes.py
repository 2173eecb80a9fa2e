"""Starting the bench's nodes as separate processes and stopping them cleanly.

Each node is started the way ``ros2 run PACKAGE EXECUTABLE --ros-args ...`` starts it: the
executable below ``<get_package_prefix(PACKAGE)>/lib/PACKAGE/`` from the ament index, found
by the lookup of this install's ``ros2 run`` (:func:`resolve_executable`).

Stopping (:meth:`Bench.stop`): SIGTERM to every node, SIGKILL to those still running after
a grace period. Every node takes SIGTERM as it takes Ctrl-C (rclpy's handlers or the node's
own: the node's ``main`` returns after its last words), and unlike SIGINT it cannot end a
node that is still importing its modules with a KeyboardInterrupt traceback (that one just
ends, silently: a node refusing its parameters stopped the others that way). Every node
runs in its own process group, so a terminal's Ctrl-C reaches only the caller, which then
stops the nodes in order; the signal goes to the whole group, so a process a node forked
gets it too. Orphans are prevented also when the caller dies without stopping: on Linux
every node gets SIGTERM when the thread that started it ends (``PR_SET_PDEATHSIG``; start
the bench from a thread that lives as long as the bench, e.g. the main thread), and an
``atexit`` hook stops a bench that is still running when the interpreter exits.
"""

from __future__ import annotations

import atexit
import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, IO, Mapping, Sequence

from .definition import CONFIG_PACKAGE, NodeProcess


class BenchError(RuntimeError):
    """The bench cannot start or a node failed (the message says which and why)."""


def resolve_executable(package: str, executable: str) -> Path:
    """Return the file ``ros2 run package executable`` runs (BenchError if there is none).

    The same lookup as the ``ros2 run`` of this install (:mod:`caster_bench.ros2cli.run`).
    """
    from ..ros2cli.common import CommandError
    from ..ros2cli.run import executable_path
    try:
        return Path(executable_path(package, executable))
    except CommandError as exc:
        if str(exc).startswith('Package'):
            raise BenchError(
                f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH='
                f'{os.environ.get("AMENT_PREFIX_PATH", "")!r}): source '
                'ros2_ws/install/setup.bash') from None
        raise BenchError(f'no executable {executable!r} in package {package!r} ({exc}); '
                         'rebuild the workspace (colcon build)') from None


def config_dir() -> str:
    """share/caster_sim/config: the installed parameter files."""
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return os.path.join(get_package_share_directory(CONFIG_PACKAGE), 'config')
    except PackageNotFoundError:
        raise BenchError(f'package {CONFIG_PACKAGE!r} is not in the ament index: source '
                         'ros2_ws/install/setup.bash') from None


def command_line(node: NodeProcess) -> list[str]:
    """Return the command line of one node (executable resolved, ``--ros-args`` added)."""
    for path in node.params_files:
        if not os.path.isfile(path):
            raise BenchError(f'parameter file {path} of node {node.name!r} does not exist')
    return [str(resolve_executable(node.package, node.executable)), *node.ros_arguments()]


_PR_SET_PDEATHSIG = 1
try:  # resolved here, not in the child: between fork and exec only the call itself runs
    _prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith('linux') \
        else None
except (OSError, AttributeError):
    _prctl = None


def _child_setup() -> None:  # runs in the child between fork and exec
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))


class RunningNode:
    """One started node process."""

    def __init__(self, node: NodeProcess, popen: subprocess.Popen, log_path: Path | None):
        self.node = node
        self.popen = popen
        self.log_path = log_path

    @property
    def name(self) -> str:
        """Return the node's name."""
        return self.node.name

    @property
    def pid(self) -> int:
        """Return the process id."""
        return self.popen.pid

    def poll(self) -> int | None:
        """Return the exit code, or None while the node runs."""
        return self.popen.poll()

    def log_tail(self, n: int = 20) -> str:
        """Return the last ``n`` lines of the node's log file (empty without one)."""
        if self.log_path is None or not self.log_path.exists():
            return ''
        return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-n:])


class Bench:
    """The bench's node processes: ``start()``, ``check()``, ``stop()``; a context manager.

    Args:
        nodes: what to start, in order (:func:`caster_bench.bench.definition.bench_nodes`).
        env: environment of the nodes (default: this process's; ROS_DOMAIN_ID and
            ROS_AUTOMATIC_DISCOVERY_RANGE come from it).
        log_dir: if given, each node's stdout and stderr go to ``<log_dir>/<name>.log``;
            otherwise to ``output`` (default: this process's stdout/stderr), which may also
            be a callable giving each node's stream from its NodeProcess (ros2 launch's
            prefixed output reads one pipe per node).
        kill_with_parent: SIGTERM the nodes if the starting thread dies (Linux).
    """

    def __init__(self, nodes: Sequence[NodeProcess], *, env: Mapping[str, str] | None = None,
                 log_dir: str | os.PathLike | None = None,
                 output: IO | Callable[[NodeProcess], IO] | None = None,
                 kill_with_parent: bool = True):
        names = [n.name for n in nodes]
        if len(set(names)) != len(names):
            raise BenchError(f'node names must be unique: {names}')
        self.nodes = list(nodes)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.output = output
        self.kill_with_parent = kill_with_parent
        self.running: list[RunningNode] = []
        self._lock = threading.Lock()

    def __enter__(self) -> 'Bench':
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> 'Bench':
        """Start every node (BenchError, with nothing left running, if one cannot start)."""
        commands = [command_line(n) for n in self.nodes]   # resolve all before starting any
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for node, cmd in zip(self.nodes, commands):
                self._start_one(node, cmd)
        except BaseException:
            self.stop()
            raise
        _live_benches.add(self)
        return self

    def _start_one(self, node: NodeProcess, cmd: list[str]) -> None:
        log_path = None
        if self.log_dir is not None:
            log_path = self.log_dir / f'{node.name}.log'
            out = open(log_path, 'wb')
        else:
            out = self.output(node) if callable(self.output) else self.output
        try:
            popen = subprocess.Popen(
                cmd, env=self.env, stdin=subprocess.DEVNULL, stdout=out,
                stderr=subprocess.STDOUT if out is not None else None,
                start_new_session=True,
                preexec_fn=_child_setup if self.kill_with_parent else None)
        finally:
            if log_path is not None:
                out.close()
        with self._lock:
            self.running.append(RunningNode(node, popen, log_path))

    def pids(self) -> dict[str, int]:
        """Return the pid of every running node by name."""
        return {r.name: r.pid for r in self.running}

    def exited(self) -> dict[str, int]:
        """Nodes that have exited already: name -> exit code."""
        return {r.name: r.popen.returncode for r in self.running if r.poll() is not None}

    def check(self) -> None:
        """Raise BenchError if a node has exited (naming it, with the end of its log)."""
        dead = self.exited()
        if dead:
            parts = []
            for r in self.running:
                if r.name in dead:
                    tail = r.log_tail()
                    parts.append(f'{r.name} (pid {r.pid}) exited with code {dead[r.name]}'
                                 + (f':\n{tail}' if tail else ''))
            raise BenchError('bench node(s) stopped: ' + '; '.join(parts))

    def stop(self, timeout: float = 10.0, term_timeout: float = 5.0) -> dict[str, int]:
        """Stop all nodes: SIGTERM, then SIGKILL after ``timeout`` (module doc).

        Waits ``term_timeout`` after SIGKILL. Returns name -> exit code (negative: killed by
        that signal). Idempotent.
        """
        with self._lock:
            running = list(self.running)
        alive = [r for r in running if r.poll() is None]
        for sig, wait in ((signal.SIGTERM, timeout), (signal.SIGKILL, term_timeout)):
            if not alive:
                break
            for r in alive:
                _signal_group(r.popen, sig)
            deadline = time.monotonic() + wait
            while alive and time.monotonic() < deadline:
                alive = [r for r in alive if r.poll() is None]
                if alive:
                    time.sleep(0.02)
        _live_benches.discard(self)
        return {r.name: r.popen.returncode for r in running}


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    """Signal the node's process group (it leads its own: start_new_session).

    Only while the node is not reaped yet, so its pid (= group id) cannot have been reused.
    """
    if popen.poll() is not None:
        return
    try:
        os.killpg(popen.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class _LiveBenches:
    """Benches still running at interpreter exit get stopped (no orphaned nodes)."""

    def __init__(self):
        self._items: list[Bench] = []
        atexit.register(self.stop_all)

    def add(self, bench: Bench) -> None:
        if bench not in self._items:
            self._items.append(bench)

    def discard(self, bench: Bench) -> None:
        if bench in self._items:
            self._items.remove(bench)

    def stop_all(self) -> None:
        for bench in list(self._items):
            bench.stop(timeout=3.0, term_timeout=2.0)


_live_benches = _LiveBenches()
