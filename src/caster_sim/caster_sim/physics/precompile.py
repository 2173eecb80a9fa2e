"""Compile the physics' numba code into numba's cache, once: ``python -m`` this module.

``python -m caster_sim.physics.precompile`` compiles (with a warm cache: loads) every
compiled function the bench's processes run, by running each the way its users do, in
one process per group and the groups in parallel:

* ``integrator``: the caster's integrator (``/caster_sim``, ``simulate``, ``chart``, the
  damper; the closed loop is the same compiled function), about 15 s of CPU when cold;
* ``rig``: the swivel rig's integrator (``/swivel_rig``, ``identify``);
* ``model``: the model's functions that Python code calls directly (the scipy reference
  solver, the limit cycle).

``scripts/setup.sh`` runs it after every build, so that no node start-up and no test pays
the cold compile, and two processes never compile the same function at the same time
(each would pay it in full). ``python -m caster_sim.physics.precompile integrator``
compiles one group in this process. One line per group with its times; exit status 1 if a
group failed.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time


def _integrator() -> None:
    from .params import CasterParams
    from .simulate import Simulator
    Simulator(CasterParams.from_case(1)).advance(0, 0.0)   # as /caster_sim starts


def _rig() -> None:
    import numpy as np

    from .swivel_rig import RigParams, RigSimulator
    sim = RigSimulator(RigParams())                         # as /swivel_rig starts
    sim.release()
    sim.advance(np.array([1e-3]))


def _model() -> None:
    import numpy as np

    from .model import N_OUT, outputs, pack
    from .params import CasterParams
    from .scipy_solver import solve_with_scipy
    params = CasterParams.from_case(1)
    solve_with_scipy(params, 0.5, duration=2e-3)
    outputs(np.zeros(4), 0.5, 0.0, 0.0, pack(params), np.empty(N_OUT))   # as cycle.py's


GROUPS = {'integrator': _integrator, 'rig': _rig, 'model': _model}


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def compile_group(name: str) -> None:
    """Compile (or load) the group ``name`` in this process and print its times."""
    t0, c0 = time.perf_counter(), _cpu_s()
    GROUPS[name]()
    print(f'precompile {name}: {time.perf_counter() - t0:.1f} s '
          f'({_cpu_s() - c0:.1f} s CPU)', flush=True)


def main(argv=None) -> int:
    """Compile the groups named (in this process), or all of them in parallel processes."""
    parser = argparse.ArgumentParser(prog='python -m caster_sim.physics.precompile',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('groups', nargs='*', metavar='GROUP',
                        help=f'one of {", ".join(GROUPS)} (default: all, in parallel)')
    args = parser.parse_args(argv)
    for name in args.groups:
        if name not in GROUPS:
            parser.error(f'group={name!r} is not one of {", ".join(GROUPS)}')
    if args.groups:
        for name in args.groups:
            compile_group(name)
        return 0
    # the longest first; the others share the second core
    procs = {name: subprocess.Popen([sys.executable, '-m', __spec__.name, name])
             for name in GROUPS}
    failed = [name for name, proc in procs.items() if proc.wait() != 0]
    if failed:
        print(f'precompile: failed: {", ".join(failed)}', file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
