"""The parameters of ``/caster_sim`` (sim_node): declarations, checks and what they build.

Every parameter is declared with a descriptor (unit, range) and validated through
:class:`caster_sim.ros.ros_params.ValidatedParameters`: the caster's physical parameters
(caster_sim.physics.params SPECS, with the Table II preset ``case``), the rates, the start
hold, the pacing and noise (caster_sim.ros.pacing), and the swivel actuator and control
loop (caster_sim.physics.actuator SPECS, caster_sim.ros.swivel_loop modes).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from caster_sim.physics.actuator import SPECS as ACTUATOR_SPECS
from caster_sim.physics.actuator import LOOP_DELAY_DEFAULT_S, Actuator
from caster_sim.physics.params import SPECS, TABLE_II, CasterParams, ParameterError
from caster_sim.ros.pacing import pacing_declarations
from caster_sim.ros.ros_params import (Decl, finite_check, float_descriptor, int_descriptor,
                                       spec_descriptor, string_descriptor)
from caster_sim.ros.swivel_loop import FREE_RUNNING, LOOP_MODES

PHYSICAL = tuple(SPECS)
PRESET_NAMES = ('eccentric_length', 'r_a', 'I_C')
ACTUATOR_NAMES = ('torque_limit_nm', 'bandwidth_hz', 'delay_s')


def _case_check(name: str, value: Any) -> None:
    CasterParams.from_case(value)   # ParameterError: 'case=8 is not a Table II case; ...'


def _spec_check(spec):
    return lambda name, value: spec.check(name, value)


def _preset(name: str):
    """Return the default of a Table II quantity: the value of the case declared before it."""
    index = {'eccentric_length': 0, 'r_a': 1, 'I_C': 2}[name]
    return lambda declared: TABLE_II[int(declared.get('case', 1))][index]


def _actuator_check(name: str, value: Any) -> None:
    Actuator(**{name: value})      # ParameterError names the value and the limit


def _mode_check(name: str, value: Any) -> None:
    if value not in LOOP_MODES:
        raise ParameterError(f'{name}={value!r} is not one of {", ".join(LOOP_MODES)}')


def declarations() -> list[Decl]:
    """Every parameter of sim_node, in declaration order."""
    defaults = CasterParams().as_dict()   # Table I / Table III (physics.params)
    decls = [Decl('case', 1, int_descriptor(
        'Table II preset (eccentric_length, r_a, I_C at 150 mm fork height); explicitly '
        'given values of those three win at startup; a change applies the preset',
        '1', 1, len(TABLE_II)), _case_check)]
    for name in PHYSICAL:
        spec = SPECS[name]
        default = _preset(name) if name in PRESET_NAMES else defaults[name]
        decls.append(Decl(name, default, spec_descriptor(spec), _spec_check(spec)))
    decls += [
        Decl('imu_rate_hz', 1000, int_descriptor(
            'samples per simulated second on /caster/imu (one Imu per sample)',
            'Hz', 10, 10000)),
        Decl('state_rate_hz', 100, int_descriptor(
            'messages per simulated second on /caster/state (<= imu_rate_hz)', 'Hz', 1,
            10000)),
        Decl('wait_for_subscribers', 0, int_descriptor(
            'hold the simulation at its start until /caster/imu has this many subscribers '
            '(the bench sets it so that its detector and recorder miss no sample)',
            '1', 0, 100)),
    ]
    return decls + pacing_declarations() + _loop_declarations()


def _loop_declarations() -> list[Decl]:
    decls = []
    for name in ACTUATOR_NAMES:
        spec = ACTUATOR_SPECS[name]
        high = None if math.isinf(spec.high) else spec.high
        decls.append(Decl(name, getattr(Actuator(), name), float_descriptor(
            spec.description, spec.unit, spec.low if high is not None else None, high),
            _actuator_check))
    delay = ACTUATOR_SPECS['loop_delay_s']
    return decls + [
        Decl('loop_delay_s', LOOP_DELAY_DEFAULT_S, float_descriptor(
            'declared loop delay: a swivel torque command acts this long (simulated) after '
            'the stamp of the Imu sample it answers, then through the actuator; the '
            'simulation holds for a command that is due and has not come (default: one Imu '
            'sample at the default 1 kHz)', delay.unit, delay.low, delay.high),
            _spec_check(delay)),
        Decl('loop_mode', FREE_RUNNING, string_descriptor(
            'how long the simulation holds for a due torque command: free_running holds '
            'while a controller is on the loop, at most command_timeout_s, then goes on '
            'without it; lockstep starts once a controller is there and always holds',
            LOOP_MODES, read_only=True), _mode_check),
        Decl('control_rate_hz', 1000, int_descriptor(
            'control periods per simulated second (the torque is held over each); a period '
            'is a whole number of Imu samples (rounded down, at least one); lockstep: '
            'imu_rate_hz must equal it', 'Hz', 1, 10000,
            read_only=True)),
        Decl('command_timeout_s', 1.0, float_descriptor(
            'wall time the simulation holds for a due torque command before /diagnostics '
            'reports it missed (free running then goes on without the controller until it '
            'answers again; lockstep keeps holding)', 's', 0.001, 3600.0),
            finite_check(0.001, 3600.0, unit='s')),
    ]


def caster_params_from(values: Mapping[str, Any]) -> CasterParams:
    """Build the CasterParams of a set of parameter values (raises ParameterError)."""
    phys = {name: float(values[name]) for name in PHYSICAL}
    case = int(values.get('case', 1))
    preset = TABLE_II.get(case)
    same = preset is not None and (phys['eccentric_length'], phys['r_a'], phys['I_C']) == preset
    return CasterParams(**phys, case=case if same else None)


def actuator_from(values: Mapping[str, Any]) -> Actuator:
    """Build the Actuator of a set of parameter values (raises ParameterError)."""
    return Actuator(**{name: float(values[name]) for name in ACTUATOR_NAMES})


def validate(candidate: Mapping[str, Any], changed: Mapping[str, Any]) -> None:
    """Run the checks across parameters (ParameterError names the values and the limit)."""
    caster_params_from(candidate)
    if candidate['state_rate_hz'] > candidate['imu_rate_hz']:
        raise ParameterError(
            f"state_rate_hz={candidate['state_rate_hz']} Hz must not exceed "
            f"imu_rate_hz={candidate['imu_rate_hz']} Hz")
    actuator_from(candidate)
    imu, ctl = candidate['imu_rate_hz'], candidate['control_rate_hz']
    if candidate['loop_mode'] != FREE_RUNNING and imu != ctl:
        raise ParameterError(f'imu_rate_hz={imu} Hz must equal control_rate_hz={ctl} Hz '
                             f'in loop_mode {candidate["loop_mode"]}')


def expand_case(given: Mapping[str, Any], current: Mapping[str, Any]) -> dict:
    """Return the preset's eccentric_length, r_a and I_C that a change of ``case`` also sets.

    Empty when ``case`` is not given or not a Table II case.
    """
    case = given.get('case')
    if isinstance(case, int) and not isinstance(case, bool) and case in TABLE_II:
        return dict(zip(PRESET_NAMES, TABLE_II[case]))
    return {}
