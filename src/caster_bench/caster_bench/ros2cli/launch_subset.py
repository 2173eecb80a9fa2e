"""The part of ``launch`` / ``launch_ros`` that the bench's launch file uses, and no more.

PyPI has no launch or launch_ros. ``ros2 launch`` here loads a Python launch file against
these stand-ins: :class:`LaunchDescription`, :class:`DeclareLaunchArgument`,
:class:`OpaqueFunction`, :class:`LaunchConfiguration` (and :class:`TextSubstitution`),
``launch_ros.actions.``:class:`Node` with ``package``, ``executable``, ``name``,
``namespace``, ``parameters`` (files, then dicts) and ``output``. :func:`installed` puts
them into ``sys.modules`` as ``launch``, ``launch.actions``, ``launch.substitutions``,
``launch_ros`` and ``launch_ros.actions`` for as long as the file loads; any other name
imported from them fails with one line naming it (:class:`Unsupported`), so a launch file
that needs more of launch says so instead of running half.
"""

from __future__ import annotations

import contextlib
import sys
import types
from typing import Any, Callable, Iterable

SUBSET = {
    'launch': ['LaunchDescription', 'LaunchContext'],
    'launch.actions': ['DeclareLaunchArgument', 'OpaqueFunction'],
    'launch.substitutions': ['LaunchConfiguration', 'TextSubstitution'],
    'launch_ros': [],
    'launch_ros.actions': ['Node'],
}


class Unsupported(Exception):
    """The launch file needs something of launch that this subset does not have."""


class LaunchContext:
    """The launch configurations (argument values) seen by substitutions and functions."""

    def __init__(self, configurations: dict[str, str] | None = None):
        self.launch_configurations: dict[str, str] = dict(configurations or {})


class TextSubstitution:
    """A literal text."""

    def __init__(self, *, text: str = ''):
        self.text = str(text)

    def perform(self, context: LaunchContext) -> str:
        """Return the text."""
        return self.text

    def describe(self) -> str:
        """Return the text quoted, as launch describes it."""
        return repr(self.text)


class LaunchConfiguration:
    """The value of a launch argument (``name:=value``) in the context."""

    def __init__(self, variable_name: str, *, default: Any = None):
        self.variable_name = str(variable_name)
        self.default = default

    def perform(self, context: LaunchContext) -> str:
        """Return the value (the default if given and the argument is not set)."""
        if self.variable_name in context.launch_configurations:
            return context.launch_configurations[self.variable_name]
        if self.default is not None:
            return perform(self.default, context)
        raise LaunchError(f"launch configuration '{self.variable_name}' does not exist")

    def describe(self) -> str:
        """Return ``LaunchConfig('name')``."""
        return f"LaunchConfig('{self.variable_name}')"


class LaunchError(Exception):
    """An error while the launch file is evaluated (launch: 'Caught exception in launch')."""


def perform(value, context: LaunchContext) -> str:
    """Evaluate a text, a substitution or a list of them to a string."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return ''.join(perform(v, context) for v in value)
    if hasattr(value, 'perform'):
        return value.perform(context)
    raise Unsupported(f'a substitution of type {type(value).__name__}')


class LaunchDescription:
    """A list of actions."""

    def __init__(self, initial_entities: Iterable | None = None):
        self.entities = list(initial_entities or [])

    def add_action(self, action) -> None:
        """Append an action."""
        self.entities.append(action)


class DeclareLaunchArgument:
    """A launch argument with its default, description and allowed choices."""

    def __init__(self, name: str, *, default_value=None,
                 description: str = 'no description given', choices=None, **unsupported):
        _refuse(unsupported, 'DeclareLaunchArgument')
        self.name = name
        self.default_value = default_value
        self.description = description
        self.choices = list(choices) if choices is not None else None

    def describe_default(self) -> str | None:
        """Return the default as ``ros2 launch --show-args`` prints it."""
        if self.default_value is None:
            return None
        if isinstance(self.default_value, str):
            return repr(self.default_value)
        items = self.default_value if isinstance(self.default_value, (list, tuple)) \
            else [self.default_value]
        return ' + '.join(repr(i) if isinstance(i, str) else i.describe() for i in items)


class OpaqueFunction:
    """A Python function called with the context; the actions it returns are launched."""

    def __init__(self, *, function: Callable, args=None, kwargs=None):
        self.function = function
        self.args = list(args or [])
        self.kwargs = dict(kwargs or {})


class Node:
    """launch_ros's Node: a ROS executable started with its parameters."""

    def __init__(self, *, executable: str, package: str | None = None, name: str | None = None,
                 namespace: str | None = None, parameters=None, output: str = 'log',
                 **unsupported):
        _refuse(unsupported, 'launch_ros.actions.Node')
        self.package = package
        self.executable = executable
        self.name = name
        self.namespace = namespace
        self.parameters = list(parameters or [])
        self.output = output


def _refuse(unsupported: dict, what: str) -> None:
    if unsupported:
        raise Unsupported(f'{what}({", ".join(sorted(unsupported))}=...)')


def _module(name: str, attrs: list[str]) -> types.ModuleType:
    module = types.ModuleType(name, f'caster-bench ros2 launch subset of {name}')
    for attr in attrs:
        setattr(module, attr, globals()[attr])

    def missing(attr):
        if attr.startswith('__'):
            raise AttributeError(attr)
        raise Unsupported(f'{name}.{attr}')
    module.__getattr__ = missing
    module.__path__ = []     # a package: `import launch.actions` works
    return module


@contextlib.contextmanager
def installed():
    """Make ``import launch`` and ``import launch_ros`` give this subset, for a while."""
    saved = {name: sys.modules.get(name) for name in SUBSET}
    modules = {name: _module(name, attrs) for name, attrs in SUBSET.items()}
    modules['launch'].actions = modules['launch.actions']
    modules['launch'].substitutions = modules['launch.substitutions']
    modules['launch_ros'].actions = modules['launch_ros.actions']
    sys.modules.update(modules)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
