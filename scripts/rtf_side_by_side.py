r"""rtf of the installed physics core, as `caster-bench perf` times it, for a side-by-side run.

Usage (one fresh process per tree, alternating, so both see the same machine):

    for tree in /work/main /path/to/other/checkout /work/main /path/to/other/checkout; do
        PYTHONPATH=$tree/ros2_ws/install/caster_sim/lib/python3.11/site-packages \
            .venv/bin/python scripts/rtf_side_by_side.py 20
    done

Prints one JSON line: the best wall time of N 12 s runs [ms] of each Table II case at 1.5
times its critical speed and of case 4 with N_W = W and mu_theta = 0.05, the median rtf
over the cases, the strong-friction rtf and the 1-minute load average.
"""

import json
import os
import statistics
import sys
import time

from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
from caster_sim.physics.stability import critical_speed

DURATION_S = 12.0


def best_wall(params: CasterParams, speed: float, repeats: int) -> float:
    """Best wall time [s] of ``repeats`` runs of DURATION_S."""
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(params, speed, DURATION_S)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    """Time every case and the strong-friction run; print the figures as JSON."""
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    simulate(CasterParams.from_case(1), 1.0, 0.1)   # load the compiled code untimed
    walls = {}
    for case in range(1, 8):
        params = CasterParams.from_case(case)
        walls[case] = best_wall(params, 1.5 * critical_speed(params).speed, repeats)
    speed = 1.5 * critical_speed(CasterParams.from_case(4)).speed
    strong = best_wall(CasterParams.from_case(4, l_N=1.0, mu_theta=0.05), speed, repeats)
    print(json.dumps({'wall_ms': {c: round(1e3 * w, 2) for c, w in walls.items()},
                      'strong_friction_wall_ms': round(1e3 * strong, 2),
                      'median_rtf': round(statistics.median(DURATION_S / w
                                                            for w in walls.values())),
                      'strong_friction_rtf': round(DURATION_S / strong),
                      'load_average_1min': os.getloadavg()[0]}))


if __name__ == '__main__':
    main()
