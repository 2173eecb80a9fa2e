"""Whether Imu samples cover a hit's window: a verdict needs the samples it is made of.

The ten-second criterion (caster_sim.physics.shimmy) measures the amplitude over the last
``window`` of samples. Fed samples that begin after the hit, or that skip part of the
response, it would still judge, from the samples it has: a detector that starts after
the hit sees a flat record and says *decayed*. The detector and the analysis of a bag
(caster_bench.analysis.hits) both ask :func:`first_uncovered` first and report such a hit
as not judged (caster_sim.ros.contract ``OUTCOME_UNJUDGED_*``).

A hit at ``t_hit`` is covered up to a sample when every spacing between consecutive
samples from the hit on is at most :data:`MAX_SPACING_SAMPLES` sample intervals, counting
the hit itself as the sample before the first one after it only when a sample came at or
before the hit (a record that begins after the hit is uncovered at its first sample).
"""

from __future__ import annotations

import numpy as np

# Up to two samples missing in a row are tolerated (the amplitude of a 10 to 50 Hz
# vibration sampled at 1 kHz barely moves); a longer spacing is a gap.
MAX_SPACING_SAMPLES = 3.5


def first_uncovered(t, t_hit: float, dt: float, prev: float | None = None) -> int | None:
    """Return the index of the first sample of ``t`` that stops covering the time from ``t_hit``.

    None: covered up to the last sample.

    Args:
        t: sample times [s], increasing.
        t_hit: the hit [s].
        dt: the sample interval [s].
        prev: the time [s] of the sample just before ``t[0]`` (None: there is none, the
            record begins at ``t[0]``).
    """
    t = np.asarray(t, dtype=float)
    if not t.size:
        return None
    before = np.concatenate([[-np.inf if prev is None else prev], t[:-1]])
    bad = t - np.maximum(before, t_hit) > MAX_SPACING_SAMPLES * dt
    i = np.flatnonzero(bad)
    return int(i[0]) if i.size else None
