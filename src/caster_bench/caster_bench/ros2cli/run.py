"""``ros2 run PKG EXE [args]`` and ``ros2 pkg prefix|executables|list|xml``.

The executable is found as ros2cli finds it (ros2pkg.api.get_executable_paths): every
executable file below ``<prefix of PKG>/lib/PKG/`` whose name is EXE, with ros2cli's
messages: ``Package 'x' not found``, ``No executable found``, ``Multiple executables
found``. Unlike ros2cli, which waits for a child process, this ``ros2 run`` *becomes* the
executable (``exec``): the node gets Ctrl-C, SIGTERM and its exit status directly, and
there is no ``[ros2run]: ...`` line after a failure (the node's own message is the last).
"""

from __future__ import annotations

import argparse
import os
import shlex

from .common import add_command, CommandError


def package_prefix(package: str) -> str | None:
    """Return the ament prefix of ``package``, None if it is not in the index."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        return get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        return None


def executable_paths(package: str) -> list[str]:
    """Every executable file under ``<prefix>/lib/<package>`` (CommandError if no package)."""
    prefix = package_prefix(package)
    if prefix is None:
        raise CommandError(f"Package '{package}' not found")
    paths = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, 'lib', package)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for name in sorted(filenames):
            path = os.path.join(dirpath, name)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def executable_path(package: str, executable: str) -> str:
    """Return the file ``ros2 run package executable`` runs (CommandError: ros2cli's text)."""
    matches = [p for p in executable_paths(package) if os.path.basename(p) == executable]
    if not matches:
        raise CommandError('No executable found')
    if len(matches) > 1:
        raise CommandError('Multiple executables found:' + ''.join(f'\n- {p}' for p in matches))
    return matches[0]


def run(args) -> int:
    """Replace this process by the executable, with the remaining arguments."""
    path = executable_path(args.package_name, args.executable_name)
    prefix = shlex.split(args.prefix) if args.prefix is not None else []
    cmd = prefix + [path] + list(args.argv)
    try:
        os.execvp(cmd[0], cmd)
    except OSError as exc:
        raise CommandError(f'cannot run {cmd[0]}: {exc.strerror}') from None
    return 1   # not reached


def register(commands) -> None:
    """Add ``run`` and ``pkg`` to the command parsers."""
    p = commands.add_parser('run', help='Run a package specific executable',
                            description='Run a package specific executable')
    p.add_argument('--prefix', help='Prefix command, which should go before the executable. '
                   'Command must be wrapped in quotes if it contains spaces '
                   "(e.g. --prefix 'gdb -ex run --args').")
    p.add_argument('package_name', help='Name of the ROS package')
    p.add_argument('executable_name', help='Name of the executable')
    p.add_argument('argv', nargs=argparse.REMAINDER,
                   help='Pass arbitrary arguments to the executable')
    p.set_defaults(func=run)

    _, verbs = add_command(commands, 'pkg', 'Various package related sub-commands')
    v = verbs.add_parser('prefix', help='Output the prefix path of a package')
    v.add_argument('package_name', help='The package name')
    v.add_argument('--share', action='store_true',
                   help='Show share directory for the package')
    v.set_defaults(func=_prefix)
    v = verbs.add_parser('executables', help='Output a list of package specific executables')
    v.add_argument('package_name', nargs='?', help='The package name')
    v.add_argument('--full-path', action='store_true', help='Show the full path of each '
                   'executable')
    v.set_defaults(func=_executables)
    v = verbs.add_parser('list', help='Output a list of available packages')
    v.set_defaults(func=_list)
    v = verbs.add_parser('xml', help='Output the XML of the package manifest or a specific tag')
    v.add_argument('package_name', help='The package name')
    v.add_argument('-t', '--tag', help='The XML tag to output (e.g. "version")')
    v.set_defaults(func=_xml)


def _packages() -> dict[str, str]:
    from ament_index_python.packages import get_packages_with_prefixes
    return get_packages_with_prefixes()


def _prefix(args) -> int:
    prefix = package_prefix(args.package_name)
    if prefix is None:
        raise CommandError('Package not found')
    print(os.path.join(prefix, 'share', args.package_name) if args.share else prefix)
    return 0


def _executables(args) -> int:
    names = [args.package_name] if args.package_name else sorted(_packages())
    for package in names:
        for path in executable_paths(package):
            print(path if args.full_path else f'{package} {os.path.basename(path)}')
    return 0


def _list(args) -> int:
    for name in sorted(_packages()):
        print(name)
    return 0


def _xml(args) -> int:
    from xml.etree import ElementTree
    prefix = package_prefix(args.package_name)
    if prefix is None:
        raise CommandError('Package not found')
    path = os.path.join(prefix, 'share', args.package_name, 'package.xml')
    try:
        text = open(path, encoding='utf-8').read()
    except OSError:
        raise CommandError(f'No package.xml found for package {args.package_name!r}') from None
    if not args.tag:
        print(text, end='')
        return 0
    tags = ElementTree.fromstring(text).findall(args.tag)
    if not tags:
        raise CommandError(f'No <{args.tag}> tag')
    for tag in tags:
        print((tag.text or '').strip())
    return 0
