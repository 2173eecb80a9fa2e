"""Declaring validated ROS 2 parameters: descriptors with units and ranges, checked changes.

Shared by every node of the bench (caster_sim and caster_bench). Two pieces:

* descriptor builders: :func:`float_descriptor`, :func:`int_descriptor`,
  :func:`bool_descriptor`, :func:`spec_descriptor` (from a
  :class:`caster_sim.physics.params.ParamSpec`). The description always carries the unit
  (``"roller speed set point [m/s]"``), so ``ros2 param describe`` shows it, and numeric
  parameters carry a ``FloatingPointRange`` / ``IntegerRange`` that rclpy enforces itself.

* :class:`ValidatedParameters`: declares a list of :class:`Decl` on a node and validates
  every later change. Its set-parameters callback is registered *before* the parameters
  are declared, so the values given at startup (``--params-file``, ``-p``) go through the
  same checks as ``ros2 param set``: a bad value in a parameter file stops the node at
  startup with the reason instead of running on nonsense.

Validation happens in three layers, in this order (rclpy's order):

1. rclpy's descriptor check: type and the closed range of the descriptor (its reason
   reads ``Parameter speed out of range Min: 0.0, Max: 15.0, value: -1.0``);
2. the per-parameter ``check`` of each :class:`Decl` (open limits, NaN...), e.g.
   ``ParamSpec.check``; it raises ``ValueError`` (``ParameterError`` is one) whose message
   names the value and the limit; that message becomes the rejection reason;
3. the node's cross-parameter ``validate(candidate, changed)`` with the values that would
   result (e.g. ``r_a < eccentric_length``, ``speed <= max_speed``). It is called only once
   every parameter is declared (during declaration the others are not known yet); call
   :meth:`ValidatedParameters.validate_all` afterwards to check the startup values as a
   whole.

Before any of that, the node's own start values are read again from its command line
(:mod:`caster_sim.ros.param_files`): rcl keeps an earlier value where a later file or
``-p`` gives another type, and keeps misspelt names, both without a word; such a value or
name stops the node with one line. At run time a parameter the node does not declare is
refused naming it, and a value of the wrong type names itself.

A rejected change leaves every parameter at its old value (rclpy stores nothing when the
callback fails). Accepted changes are handed to ``on_change(changed)`` after rclpy stored
them, so the node can apply them at once (no restart).

``ros2 param set /treadmill speed 3`` sends an *integer*; for parameters declared as
doubles the helper converts integers to doubles before rclpy's type check (in the node's
pre-set callback), so whole numbers work on the command line. The same is done for the
startup overrides (``-p speed:=3``, ``speed: 3`` in a parameter file) before declaring.

The helper owns the node's pre-set-parameters callback (rclpy concatenates the lists that
several pre-set callbacks return, so a node must have only one): pass ``expand`` to add
parameters to a change (``case`` -> the preset's ``r_a``, ``I_C``, ``eccentric_length``).

Example::

    params = ValidatedParameters(node, [
        Decl('max_speed', 15.0, float_descriptor('largest roller speed', 'm/s', 0.0, 15.0),
             check=positive),
        Decl('speed', 0.0, float_descriptor('roller speed set point', 'm/s', 0.0, 15.0)),
    ], validate=check_speed_below_max, on_change=apply)
    params.validate_all()          # raises ValueError if the startup values do not fit
    params['speed']                # current value
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter

from caster_sim.physics.params import value_text
from caster_sim.ros import param_files

# rclpy's FloatingPointRange is closed; open limits ((0, x]) are checked by Decl.check.
Check = Callable[[str, Any], Any]
Validate = Callable[[Mapping[str, Any], Mapping[str, Any]], None]


def _text(description: str, unit: str) -> str:
    return f'{description} [{unit}]' if unit else description


def float_descriptor(description: str, unit: str, low: Optional[float] = None,
                     high: Optional[float] = None, *, low_open: bool = False,
                     read_only: bool = False) -> ParameterDescriptor:
    """Describe a double parameter: ``description [unit]``, range [low, high] if given.

    ``low_open`` only changes the text (``(low, high]``); enforce it with a ``check``.
    """
    d = ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE,
                            description=_text(description, unit), read_only=read_only)
    if low is not None and high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                     to_value=float(high), step=0.0)]
        left = '(' if low_open else '['
        d.additional_constraints = f'{left}{low:g}, {high:g}] {unit}'.rstrip()
    return d


def int_descriptor(description: str, unit: str, low: Optional[int] = None,
                   high: Optional[int] = None, *, read_only: bool = False
                   ) -> ParameterDescriptor:
    """Describe an integer parameter: ``description [unit]``, range [low, high] if given."""
    d = ParameterDescriptor(type=ParameterType.PARAMETER_INTEGER,
                            description=_text(description, unit), read_only=read_only)
    if low is not None and high is not None:
        d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        d.additional_constraints = f'[{low}, {high}] {unit}'.rstrip()
    return d


def bool_descriptor(description: str, *, read_only: bool = False) -> ParameterDescriptor:
    """Describe a boolean parameter."""
    return ParameterDescriptor(type=ParameterType.PARAMETER_BOOL, description=description,
                               read_only=read_only)


def string_descriptor(description: str, choices: Sequence[str] = (), *,
                      read_only: bool = False) -> ParameterDescriptor:
    """Describe a string parameter; ``choices`` go into the description (a Decl checks them)."""
    text = description + (f" (one of: {', '.join(choices)})" if choices else '')
    return ParameterDescriptor(type=ParameterType.PARAMETER_STRING, description=text,
                               read_only=read_only)


def spec_descriptor(spec, name: str = '') -> ParameterDescriptor:
    """Describe a physical parameter from its ``ParamSpec`` (unit, range, equation)."""
    text = spec.description + (f', eq. {spec.equation}' if spec.equation else '')
    return float_descriptor(text, spec.unit, spec.low, spec.high, low_open=spec.low_open)


def finite_check(low: Optional[float] = None, high: Optional[float] = None, *,
                 unit: str = '', low_open: bool = False) -> Check:
    """Make a ``Decl.check`` for a finite number in [low, high] (or (low, high]: low_open).

    The message names the value and the limit, e.g. ``max_speed=0 m/s must be > 0 m/s``.
    """
    u = f' {unit}' if unit else ''

    def check(name: str, value: Any) -> float:
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f'{name}={x} is not a finite number')
        if low is not None and (x <= low if low_open else x < low):
            raise ValueError(f'{name}={value_text(x)}{u} must be {">" if low_open else ">="} '
                             f'{value_text(low)}{u}')
        if high is not None and x > high:
            raise ValueError(f'{name}={value_text(x)}{u} must be <= {value_text(high)}{u}')
        return x
    return check


@dataclass(frozen=True)
class Decl:
    """One parameter to declare: name, default value, descriptor, optional value check.

    ``default`` may be a callable ``default(values)`` of the values declared before it
    (e.g. a preset picked by an earlier parameter); an override from the command line or a
    parameter file still wins over it. ``check(name, value)`` raises ``ValueError`` with a
    message naming the value and the limit (``ParamSpec.check`` has exactly that
    signature).
    """

    name: str
    default: Any
    descriptor: ParameterDescriptor
    check: Optional[Check] = None


class ValidatedParameters:
    """Declares ``decls`` on ``node`` with validation registered first (see module doc).

    Args:
        node: the rclpy node (parameters must not be declared yet).
        decls: the parameters, declared in this order.
        validate: ``validate(candidate, changed)``: ``candidate`` maps every declared name
            to the value it would have after the change, ``changed`` only the changed ones;
            raise ``ValueError`` to reject (its message is the reason).
        on_change: ``on_change(changed)`` after an accepted change was stored (not called
            for the declarations themselves).
        expand: ``expand(changed, current) -> dict`` of further parameters to set in the same
            atomic change (explicitly given ones are never overwritten).
        argv: the node's command line, whose ``--params-file`` and ``-p`` values are
            checked (caster_sim.ros.param_files; default ``sys.argv``).

    A change of a parameter the node does not declare is refused naming it (rclpy 7.1.6
    says ``undeclared parameter(s): []``).
    """

    def __init__(self, node, decls: Sequence[Decl], validate: Optional[Validate] = None,
                 on_change: Optional[Callable[[Mapping[str, Any]], None]] = None,
                 expand: Optional[Callable[[Mapping[str, Any], Mapping[str, Any]],
                                           Mapping[str, Any]]] = None,
                 argv: Optional[Sequence[str]] = None):
        self._node = node
        self._decls = {d.name: d for d in decls}
        self._validate = validate
        self._on_change = on_change
        self._expand = expand
        self._ready = False
        # Registered BEFORE declaring: startup overrides are validated like later changes.
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        declared: dict[str, Any] = {}
        # rcl drops a later value of another type and keeps misspelt names silently: the
        # node's own command line is checked first (param_files), ParamFileError if bad
        given = {name: node.describe_parameter(name) for name in node._parameters}
        param_files.check_node(node.get_name(), node.get_fully_qualified_name(),
                               {**given, **{d.name: d.descriptor for d in decls}}, argv)
        node._check_undeclared_parameters = self._check_undeclared
        self._apply_descriptor = node._apply_descriptor
        node._apply_descriptor = self._apply_descriptor_naming
        self._coerce_overrides(node)
        for d in decls:
            default = d.default(dict(declared)) if callable(d.default) else d.default
            declared[d.name] = node.declare_parameter(d.name, default, d.descriptor).value
        self._ready = True

    # -- access -------------------------------------------------------------------------
    @property
    def values(self) -> dict[str, Any]:
        """Current value of every parameter declared here."""
        return {name: self._node.get_parameter(name).value for name in self._decls}

    def __getitem__(self, name: str) -> Any:
        return self._node.get_parameter(name).value

    def validate_all(self) -> None:
        """Run ``validate`` on the current values as a whole (call after construction).

        Raises ``ValueError`` with the reason: a node calls this once at startup so that an
        inconsistent parameter file (e.g. ``r_a`` beyond ``eccentric_length``) stops it.
        """
        if self._validate is not None:
            self._validate(self.values, {})

    # -- rclpy callbacks ------------------------------------------------------------------
    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        out = [self._coerce(p) for p in params]
        if self._expand is not None and self._ready:
            given = {p.name: p.value for p in out}
            extra = self._expand(given, self.values) or {}
            out += [Parameter(k, value=v) for k, v in extra.items() if k not in given]
        return out

    def _check_undeclared(self, parameters: list[Parameter]) -> None:
        # replaces rclpy's Node._check_undeclared_parameters, whose generator is used up
        # by any() before the names are listed: its reason named none
        node = self._node
        unknown = [p.name for p in parameters if p.name not in node._parameters]
        if unknown and not node._allow_undeclared_parameters:
            close = param_files.closest(unknown[0], node._parameters)
            raise ParameterNotDeclaredException(
                ', '.join(unknown) + f' (not a parameter of {node.get_fully_qualified_name()}'
                + (f"; did you mean '{close}'?" if close else '') + ')')

    def _apply_descriptor_naming(self, parameter: Parameter, descriptor=None,
                                 check_read_only: bool = True) -> SetParametersResult:
        # wraps rclpy's Node._apply_descriptor, whose type refusal names neither the
        # parameter nor the value; the reason keeps its start (rclpy tests for it)
        result = self._apply_descriptor(parameter, descriptor, check_read_only)
        if not result.successful and result.reason.startswith(('Wrong parameter type',
                                                               'Static parameter')):
            d = self._node.describe_parameter(parameter.name) if descriptor is None \
                else descriptor
            allowed = d.additional_constraints
            value = parameter.value
            value = list(value) if hasattr(value, '__len__') and not isinstance(value, str) \
                else value        # rclpy holds arrays as array('d', ...)
            result.reason += (f' for {parameter.name}={value!r}'
                              + (f' (allowed: {allowed})' if allowed else ''))
        return result

    def _coerce_overrides(self, node) -> None:
        # rclpy keeps the --ros-args / params-file values in Node._parameter_overrides (a
        # dict name -> Parameter; no public accessor in Jazzy). Integers given for double
        # parameters become doubles; anything else is left for rclpy's own type check.
        overrides = getattr(node, '_parameter_overrides', None)
        if isinstance(overrides, dict):
            for name, p in list(overrides.items()):
                if name in self._decls and isinstance(p, Parameter):
                    overrides[name] = self._coerce(p)

    def _coerce(self, p: Parameter) -> Parameter:
        d = self._decls.get(p.name)
        if (d is not None and p.type_ == Parameter.Type.INTEGER
                and d.descriptor.type == ParameterType.PARAMETER_DOUBLE):
            return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        return p

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changed = {p.name: p.value for p in params if p.name in self._decls}
        try:
            for name, value in changed.items():
                if value is None:
                    raise ValueError(f'{name} cannot be unset')
                check = self._decls[name].check
                if check is not None:
                    check(name, value)
            if self._validate is not None and self._ready:
                self._validate({**self.values, **changed}, changed)
        except (ValueError, TypeError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if self._ready and self._on_change is not None:
            changed = {p.name: p.value for p in params if p.name in self._decls}
            if changed:
                self._on_change(changed)


def declared_names(decls: Iterable[Decl]) -> list[str]:
    """Return the names of ``decls`` in order (for documentation and tests)."""
    return [d.name for d in decls]
