"""``ros2 launch PKG FILE [name:=value ...]``: a Python launch file on the bench's process code.

The file is found as ros2launch finds it (the one file of that name below
``<prefix>/share/PKG``, or a path), evaluated against :mod:`.launch_subset` (what
``bench.launch.py`` needs of launch and launch_ros), and its nodes are started and stopped
by :class:`caster_bench.bench.processes.Bench`, the process code of ``caster-bench run``:
each node in its own process group, SIGINT to every node on Ctrl-C or SIGTERM, SIGTERM
after 5 s, SIGKILL after 5 s more. The output is launch's: ``[INFO] [launch]: ...`` lines,
``[INFO] [sim_node-1]: process started with pid [N]``, each line of a node with
``output='screen'`` prefixed ``[sim_node-1] ``, ``process has finished cleanly [pid N]`` or
``process has died [pid N, exit code C, cmd '...'].``; ``output='log'`` nodes write to
``<log dir>/<name>-N-stdout_stderr.log``. ``-s/--show-args`` prints the arguments.

Exit status: 0 when every node finished cleanly; 1 when the launch file failed
(``[ERROR] [launch]: Caught exception in launch ...``, e.g. ``case:=9``) or a node exited
with an error (launch itself returns 0 then: this one lets a script see it); 2 for
something the subset does not provide (one line naming it).
"""

from __future__ import annotations

import datetime as _dt
import os
import runpy
import signal
import socket
import threading
import time

from .common import CommandError, not_provided
from . import launch_subset as L

SIGINT_GRACE_S = 5.0      # launch's sigterm_timeout
SIGTERM_GRACE_S = 5.0     # launch's sigkill_timeout


def share_file(package: str, file_name: str) -> str:
    """Return the one file named ``file_name`` under the share directory of ``package``."""
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        share = get_package_share_directory(package)
    except PackageNotFoundError as exc:
        raise CommandError(f"Package '{package}' not found: {exc}") from None
    found = [os.path.join(root, name) for root, _, files in os.walk(share)
             for name in files if name == file_name]
    if not found:
        raise CommandError(f"file '{file_name}' was not found in the share directory of "
                           f"package '{package}' which is at '{share}'")
    if len(found) > 1:
        raise CommandError(f"file '{file_name}' was found more than once in the share "
                           f"directory of package '{package}': ["
                           + ', '.join(f"'{p}'" for p in found) + ']')
    return found[0]


def parse_arguments(items: list[str]) -> dict[str, str]:
    """``name:=value`` arguments (the last of a name wins), as ros2launch parses them."""
    out: dict[str, str] = {}
    for item in items:
        n = item.count(':=')
        if n == 0 or item.startswith(':=') or (n == 1 and item.endswith(':=')):
            raise CommandError(f"malformed launch argument '{item}', expected format "
                               "'<name>:=<value>'")
        name, value = item.split(':=', 1)
        out[name] = value
    return out


def evaluate(path: str, arguments: dict[str, str]):
    """Load the launch file, evaluate it; (declared arguments, Node actions, context)."""
    with L.installed():
        try:
            module = runpy.run_path(path)
        except L.Unsupported as exc:
            raise not_provided(f'ros2 launch: {exc} (needed by {path})') from None
        if 'generate_launch_description' not in module:
            raise CommandError(f"launch file '{path}' has no generate_launch_description()")
        description = module['generate_launch_description']()
    context = L.LaunchContext(arguments)
    declared, nodes = [], []

    def visit(entities):
        for entity in entities:
            if isinstance(entity, L.LaunchDescription):
                visit(entity.entities)
            elif isinstance(entity, L.DeclareLaunchArgument):
                declared.append(entity)
                conf = context.launch_configurations
                if entity.name not in conf:
                    if entity.default_value is None:
                        continue    # checked below, after --show-args had its chance
                    conf[entity.name] = L.perform(entity.default_value, context)
                if entity.choices is not None and conf[entity.name] not in entity.choices:
                    raise L.LaunchError(
                        f"Argument '{entity.name}' provided value '{conf[entity.name]}' is "
                        f'not valid. Valid options are: {entity.choices}')
            elif isinstance(entity, L.OpaqueFunction):
                visit(entity.function(context, *entity.args, **entity.kwargs) or [])
            elif isinstance(entity, L.Node):
                nodes.append(entity)
            else:
                raise L.Unsupported(f'the action {type(entity).__name__}')
    return description, visit, declared, nodes, context


def show_arguments(declared) -> None:
    """Print the declared arguments as ``ros2 launch --show-args`` does."""
    print("Arguments (pass arguments as '<name>:=<value>'):")
    for arg in declared:
        text = f"\n    '{arg.name}':\n        {arg.description}"
        default = arg.describe_default()
        if default is not None:
            text += f'\n        (default: {default})'
        print(text)
    if not declared:
        print('\n  No arguments.')


class _Log:
    """launch's console log lines: ``[LEVEL] [logger]: message``."""

    def __init__(self, log_dir: str):
        self.lock = threading.Lock()
        self.file = open(os.path.join(log_dir, 'launch.log'), 'a')

    def __call__(self, level: str, logger: str, text: str) -> None:
        line = f'[{level}] [{logger}]: {text}'
        with self.lock:
            print(line, flush=True)      # launch logs every level to the screen (stdout)
            self.file.write(f'{time.time():.7f} {line}\n')
            self.file.flush()


def log_directory() -> str:
    """Make a new ``<ROS_LOG_DIR or ~/.ros/log>/<time>-<host>-<pid>`` directory (launch's)."""
    base = os.environ.get('ROS_LOG_DIR') or os.path.join(
        os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros'), 'log')
    stamp = _dt.datetime.now().strftime('%Y-%m-%d-%H-%M-%S-%f')
    path = os.path.join(base, f'{stamp}-{socket.gethostname()}-{os.getpid()}')
    os.makedirs(path, exist_ok=True)
    return path


def node_processes(nodes, context):
    """Return the bench's NodeProcess entries for the Node actions (Unsupported if it cannot)."""
    from ..bench.definition import NodeProcess
    out = []
    for n in nodes:
        if not n.package or not n.name:
            raise L.Unsupported('a Node without package= and name=')
        if n.namespace not in (None, '', '/'):
            raise L.Unsupported('Node(namespace=...)')
        files, values = [], {}
        for item in n.parameters:
            if isinstance(item, dict):
                values.update({L.perform(k, context) if not isinstance(k, str) else k: v
                               for k, v in item.items()})
            elif values:
                raise L.Unsupported('a parameter file after a parameter dict in Node(...)')
            else:
                files.append(L.perform(item, context) if not isinstance(item, str) else item)
        out.append(NodeProcess(n.package, n.executable, n.name, tuple(files), values))
    return out


def _pump(stream, prefix: str) -> None:
    for raw in iter(stream.readline, b''):
        text = raw.decode(errors='replace').rstrip('\n')
        print(f'{prefix} {text}', flush=True)
    stream.close()


def run_nodes(processes, outputs: list[str], log: _Log, log_dir: str) -> int:
    """Start the nodes, show their output, stop them on Ctrl-C/SIGTERM; the exit status."""
    from ..bench.processes import Bench, BenchError
    labels = {p.name: f'{p.executable}-{i}' for i, p in enumerate(processes, 1)}
    readers, write_ends = [], []

    def output_of(proc):
        label = labels[proc.name]
        if outputs[processes.index(proc)] != 'screen':
            f = open(os.path.join(log_dir, f'{label}-stdout_stderr.log'), 'wb')
            write_ends.append(f)
            return f
        r, w = os.pipe()
        reader = threading.Thread(target=_pump, args=(os.fdopen(r, 'rb'), f'[{label}]'),
                                  daemon=True)
        readers.append(reader)
        w = os.fdopen(w, 'wb')
        write_ends.append(w)
        return w

    stop = threading.Event()
    reason = []

    def on_signal(signum, frame):
        if not stop.is_set():
            reason.append(signum)
        stop.set()
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    bench = Bench(processes, output=output_of)
    try:
        try:
            bench.start()
        except BenchError as exc:
            log('ERROR', 'launch', f'Caught exception in launch (see debug for traceback): {exc}')
            return 1
        finally:
            for w in write_ends:
                w.close()
        for r in readers:
            r.start()
        for run in bench.running:
            log('INFO', labels[run.name], f'process started with pid [{run.pid}]')
        reported: set[str] = set()
        failed = False
        while len(reported) < len(bench.running):
            for run in bench.running:
                code = run.poll()
                if code is None or run.name in reported:
                    continue
                reported.add(run.name)
                failed |= _report_exit(log, labels[run.name], run, code)
            if stop.is_set():
                break
            time.sleep(0.05)
        if stop.is_set():
            if reason and reason[0] == signal.SIGINT:
                log('WARNING', 'launch', 'user interrupted with ctrl-c (SIGINT)')
            else:
                log('WARNING', 'launch', 'stopping: SIGTERM received')
            for run in bench.running:
                if run.poll() is None:
                    label = labels[run.name]
                    log('INFO', label, f"sending signal 'SIGINT' to process[{label}]")
            bench.stop(timeout=SIGINT_GRACE_S, term_timeout=SIGTERM_GRACE_S)
            for run in bench.running:
                if run.name not in reported:
                    reported.add(run.name)
                    failed |= _report_exit(log, labels[run.name], run, run.poll())
        for r in readers:
            r.join(2.0)
        return 1 if failed else 0
    finally:
        bench.stop(timeout=SIGINT_GRACE_S, term_timeout=SIGTERM_GRACE_S)
        for s, handler in old.items():
            signal.signal(s, handler)


def _report_exit(log: _Log, label: str, run, code: int) -> bool:
    if code == 0:
        log('INFO', label, f'process has finished cleanly [pid {run.pid}]')
        return False
    cmd = ' '.join(run.popen.args)
    log('ERROR', label, f"process has died [pid {run.pid}, exit code {code}, cmd '{cmd}'].")
    return True


def launch(args) -> int:
    """Run ``ros2 launch``."""
    if os.path.isfile(args.package_name):
        path = args.package_name
        extra = [args.launch_file_name] if args.launch_file_name else []
    else:
        if args.launch_file_name is None:
            raise CommandError('No launch file supplied')
        path = share_file(args.package_name, args.launch_file_name)
        extra = []
    if args.print:
        raise not_provided('ros2 launch --print', ['--show-args'])
    arguments = parse_arguments(extra + list(args.launch_arguments))
    try:
        description, visit, declared, nodes, context = evaluate(path, arguments)
        if args.show_args:
            visit_declarations(description, declared)
            show_arguments(declared)
            return 0
        log_dir = log_directory()
        log = _Log(log_dir)
        log('INFO', 'launch', f'All log files can be found below {log_dir}')
        log('INFO', 'launch', 'Default logging verbosity is set to INFO')
        try:
            visit(description.entities)
            missing = [a for a in declared if a.name not in context.launch_configurations]
            if missing:
                a = missing[0]
                raise L.LaunchError(
                    f"Included launch description missing required argument '{a.name}' "
                    f"(description: '{a.description}'), given: [{', '.join(arguments)}]")
            processes = node_processes(nodes, context)
        except L.Unsupported:
            raise
        except Exception as exc:  # noqa: B902 - launch reports any error of the file so
            log('ERROR', 'launch', f'Caught exception in launch (see debug for traceback): '
                f'{exc}')
            return 1
    except L.Unsupported as exc:
        raise not_provided(f'ros2 launch: {exc} (needed by {path})') from None
    if not processes:
        return 0
    return run_nodes(processes, [n.output for n in nodes], log, log_dir)


def visit_declarations(description, declared) -> None:
    """Collect the declared arguments without running functions (for --show-args)."""
    for entity in description.entities:
        if isinstance(entity, L.DeclareLaunchArgument):
            declared.append(entity)
        elif isinstance(entity, L.LaunchDescription):
            visit_declarations(entity, declared)


def register(commands) -> None:
    """Add ``launch`` to the command parsers."""
    from .common import refuse_options
    p = commands.add_parser('launch', help='Run a launch file', description='Run a launch '
                            'file (the subset of launch that the bench uses: see ros2 launch '
                            'in docs/commands.md)')
    p.add_argument('-n', '--noninteractive', action='store_true',
                   help='Run the launch system non-interactively (always the case here)')
    p.add_argument('-d', '--debug', action='store_true', help='(accepted, no effect here)')
    group = p.add_mutually_exclusive_group()
    group.add_argument('-p', '--print', '--print-description', action='store_true',
                       help='Print the launch description (not provided)')
    group.add_argument('-s', '--show-args', '--show-arguments', action='store_true',
                       help='Show arguments that may be given to the launch file.')
    refuse_options(p, (('-a', '--show-all-subprocesses-output'), 0),
                   (('--launch-prefix',), 1), (('--launch-prefix-filter',), 1))
    p.add_argument('package_name', help='Name of the ROS package which contains the launch '
                   'file')
    p.add_argument('launch_file_name', nargs='?', help='Name of the launch file')
    p.add_argument('launch_arguments', nargs='*', help='Arguments to the launch file; '
                   "'<name>:=<value>' (for duplicates, last one wins)")
    p.set_defaults(func=launch)
