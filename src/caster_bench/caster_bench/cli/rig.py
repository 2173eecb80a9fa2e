"""`caster-bench rig`: record a free swing on the swivel pendulum rig (Ioi et al., Fig. 5).

Starts the rig node (caster_sim/swivel_rig_node) and the recorder as processes on DDS,
resolved as `ros2 run` does, releases the pendulum from release_angle once a held stretch
is recorded, waits until it has stopped for good (plus a second of rest), stops both and
prints the bag. `caster-bench identify BAG` then measures c_A and mu_theta from it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.physics.swivel_rig import ALL_SPECS
from caster_sim.ros.pacing import NOISE_SEED_MAX, PACING_SPECS

from ._common import argument_type, number, output_dir, parse_set, print_json

_RTF = PACING_SPECS['real_time_factor']
# The rig node's other parameters a run may set (the noise as both simulator nodes
# declare it, caster_sim.ros.pacing).
_NODE = {
    'accel_noise_std': PACING_SPECS['accel_noise_std'],
    'gyro_noise_std': PACING_SPECS['gyro_noise_std'],
    'noise_seed': ParamSpec('1', 'noise seed', 0.0, float(NOISE_SEED_MAX)),
    'imu_rate_hz': ParamSpec('Hz', 'Imu samples per simulated second', 10.0, 10000.0),
}
_INTEGER = ('noise_seed', 'imu_rate_hz')
_MAX_SWING = ParamSpec('s', 'longest swing', 0.0, 1.0e5, low_open=True)


def register(sub) -> None:
    """Add ``caster-bench rig`` to the sub-command parsers."""
    names = ', '.join([*ALL_SPECS, *_NODE])
    p = sub.add_parser('rig', help='record a free swing on the swivel pendulum rig',
                       description=__doc__.split('\n\n', 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   type=argument_type(rig_setting),
                   help=f'a parameter of the rig node (SI units); names: {names}')
    p.add_argument('--bag-dir', default='bags', metavar='DIR', type=output_dir,
                   help='directory of the recording (default bags/; created if missing)')
    p.add_argument('--real-time-factor', type=number('real_time_factor', _RTF), default=5.0,
                   metavar='F',
                   help='simulated seconds per wall second (default 5)')
    p.add_argument('--max-swing', type=number('max_swing', _MAX_SWING), default=300.0,
                   metavar='S',
                   help='give up if the swing has not died out S simulated seconds after '
                   'the release (default 300)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(func=run)


def rig_setting(item: str) -> tuple[str, float]:
    """One --set NAME=VALUE of the rig node, checked against its range."""
    name, sep, value = item.partition('=')
    spec = ALL_SPECS.get(name) or _NODE.get(name)
    if not sep or spec is None:
        raise ParameterError(f'--set {item!r}: expected NAME=VALUE with NAME one of '
                             f'{", ".join([*ALL_SPECS, *_NODE])}')
    x = spec.check(name, value)
    if name in _INTEGER:
        if x != int(x):
            raise ParameterError(f'{name}={value} must be a whole number; allowed range '
                                 f'{spec.range_text()}')
        x = int(x)
    return name, x


def parse_rig_set(items) -> dict:
    """--set items of the rig node (pairs from :func:`rig_setting`, or texts) by name.

    A name given twice is refused, as by every command's --set.
    """
    return parse_set([rig_setting(i) if isinstance(i, str) else i for i in items])


def run(args) -> int:
    """Run ``caster-bench rig``; return the exit status."""
    from ..bench.processes import BenchError
    from ..identify.rig_run import record_swing

    parameters = parse_rig_set(args.set)
    rtf, max_swing = args.real_time_factor, args.max_swing     # checked while parsing
    err = sys.stderr if args.json else sys.stdout

    def say(text: str) -> None:
        print(f'caster-bench rig: {text}', file=err, flush=True)

    os.makedirs(args.bag_dir, exist_ok=True)
    bag = os.path.join(os.path.abspath(args.bag_dir), time.strftime('swivel_rig_%Y%m%d_%H%M%S'))
    if os.path.exists(bag):
        raise ParameterError(f'bag {bag} exists already; it is never overwritten')
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        say(f'recording to {bag}')
        result = record_swing(parameters, bag, rtf, max_swing, say=say, stop=stop,
                              output=sys.stderr if args.json else None)
    except BenchError as exc:
        say(f'error: {exc}')
        if os.path.isdir(bag):
            say(f'bag (incomplete swing): {bag}')
        return 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if args.json:
        print_json({'bag': result.bag, 'released_at_s': result.released_at_s,
                    'rest_at_s': result.rest_at_s, 'turns': result.turns})
    else:
        say(f'bag: {result.bag}')
    return 0
