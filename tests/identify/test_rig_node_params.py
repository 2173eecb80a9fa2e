"""The rig node and the simulator declare their pacing and noise parameters from one place.

And `caster-bench rig --set` checks the very ranges the rig node declares.
"""

from __future__ import annotations

import math

from caster_bench.cli.rig import _NODE, _RTF
from caster_sim.ros.sim_params import declarations as sim_declarations
from caster_sim.nodes.swivel_rig_node import declarations as rig_declarations


def _ranges(decls):
    out = {}
    for d in decls:
        r = list(d.descriptor.floating_point_range) or list(d.descriptor.integer_range)
        out[d.name] = (d.default, d.descriptor.description, r[0].from_value, r[0].to_value) \
            if r else (d.default, d.descriptor.description)
    return out


def test_the_pacing_parameters_are_declared_alike_and_checked_alike():
    sim, rig = _ranges(sim_declarations()), _ranges(rig_declarations())
    shared = ('real_time_factor', 'publish_clock', 'accel_noise_std', 'gyro_noise_std',
              'noise_seed')
    for name in shared:
        assert sim[name] == rig[name], name
    for name, spec in [('real_time_factor', _RTF), *_NODE.items()]:
        low, high = rig[name][2:]
        assert (spec.low, spec.high) == (low, high), name
        assert not math.isnan(spec.check(name, high))
