"""The ``ros2`` entry point: a sourced ROS 2 installation wins, else ros2cli's verbs here.

Exit status as ros2cli: 0 done; 1 a verb failed (its message on stderr); 2 argparse's
usage errors and, here, anything ros2cli has that this ros2 does not provide; 2 too after
Ctrl-C (ros2cli returns ``signal.SIGINT``), 15 after SIGTERM. No traceback reaches the
user: an unexpected error is one line (``CASTER_BENCH_ROS2_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from . import native
from .common import CommandError, not_provided, NOT_PROVIDED_STATUS, NotProvided

PROVIDED = ['bag', 'interface', 'launch', 'node', 'param', 'pkg', 'run', 'service', 'topic']
# the other commands of a ros-base install (ros2cli's extensions), refused by name
NOT_PROVIDED = ['action', 'component', 'control', 'daemon', 'doctor', 'extension_points',
                'extensions', 'lifecycle', 'multicast', 'security', 'wtf']


def build_parser() -> argparse.ArgumentParser:
    """Return the ``ros2`` parser with every command and verb."""
    from . import bag, interface, launch, node, param, run, service, topic
    parser = argparse.ArgumentParser(
        prog='ros2', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='ros2 is an extensible command-line tool for ROS 2. This one is the '
                    "caster-bench ros2 on rclpy: ros2cli's commands "
                    f'{", ".join(PROVIDED)} (a sourced ROS 2 installation\'s ros2 wins).')
    parser.add_argument('--use-python-default-buffering', action='store_true',
                        help='Do not force line buffering in stdout')
    commands = parser.add_subparsers(title='Commands',
                                     metavar='Call `ros2 <command> -h` for more detailed usage.')
    for module in (bag, interface, launch, node, param, run, service, topic):  # run adds pkg
        module.register(commands)
    for name in NOT_PROVIDED:
        p = commands.add_parser(name, add_help=False)
        p.add_argument('rest', nargs=argparse.REMAINDER)
        p.set_defaults(func=_refuse(f'ros2 {name}'))
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    return parser


def _refuse(what: str):
    def refuse(args):
        raise not_provided(what, PROVIDED)
    return refuse


def run(argv: list[str]) -> int:
    """Parse and run one command here; the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.use_python_default_buffering:
        sys.stdout.reconfigure(line_buffering=True)
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        return int(signal.SIGINT)
    except NotProvided as exc:
        print(exc, file=sys.stderr)
        return NOT_PROVIDED_STATUS
    except CommandError as exc:
        print(exc, file=sys.stderr)
        return 1
    except BrokenPipeError:
        # the reader went away (`ros2 topic echo ... | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # noqa: B902 - one line, never a traceback, for the user
        from rclpy.executors import ExternalShutdownException
        if isinstance(exc, ExternalShutdownException):
            return int(signal.SIGTERM)
        if os.environ.get('CASTER_BENCH_ROS2_DEBUG'):
            raise
        print(f'ros2: error: {type(exc).__name__}: {exc} (CASTER_BENCH_ROS2_DEBUG=1 shows '
              'where)', file=sys.stderr)
        return 1
    return int(rc or 0)


def main(argv: list[str] | None = None) -> int:
    """Run ``ros2``: hand over to a sourced ROS 2 installation's, else run it here."""
    argv = sys.argv[1:] if argv is None else list(argv)
    path, error = native.choose(os.environ)
    if error:
        print(error, file=sys.stderr)
        return NOT_PROVIDED_STATUS
    if path is not None:
        os.execv(path, [path, *argv])
    return run(argv)


if __name__ == '__main__':
    sys.exit(main())
