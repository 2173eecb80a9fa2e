"""Occurrence speed and bistability per design, from the sweep's points.

Occurrence speed (the paper's Sec. IV-B): the lowest roller speed at which the vibration
after the pendulum's hit continues for more than ten seconds. On the chart's speed grid
the first speed with shimmy brackets it with the speed before (no shimmy); the bracket is
then narrowed by bisection to the stated resolution: each round evaluates the middle of
every open bracket (all designs at once, spread over the workers) and keeps the half that
still shimmies at its top. The points tried depend on the verdicts only, never on the
number of workers, so every executor gives the same answer. The reported
occurrence speed is the lowest speed found to shimmy; the speed below it (within the
resolution) did not.

Bistability, found by sweeping the speed *down* with the state carried over: start on a
fully developed shimmy somewhat above the occurrence speed (the end state of that grid
run), step down the grid speeds without any new hit, each run starting from the end state
of the previous one, until the vibration dies out; then bisect between the last speed where
it persisted (starting from that speed's end state) and the first where it died. Between that lowest persisting speed and
the occurrence speed, straight running survives the standard hit but a shimmy, once
started (by a larger disturbance), goes on: the bistable band. (Sweeping *up* with the
state carried over is what the grid does with a hit at every speed from straight
running.) When the pendulum's peak force is one of the chart's axes, the speeds where a
smaller hit decays but a larger one shimmies are reported too (:func:`hit_size_bands`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .sweep import PointTask, SweepEngine


@dataclass
class Occurrence:
    """Occurrence speed of one design (None: no shimmy up to the highest speed tried)."""

    speed: float | None = None
    below: float | None = None      # highest speed known not to shimmy below it
    below_grid: bool = False        # the lowest grid speed already shimmies
    result: dict | None = None      # the point at `speed` (its end state starts the sweep)
    points: int = 0                 # refinement points evaluated


@dataclass
class Persistence:
    """Lowest speed down to which a shimmy started at the occurrence speed persists."""

    speed: float | None = None      # lowest speed where it persisted (None: not searched)
    dies_at: float | None = None    # highest speed tried below it where it died
    at_grid_bottom: bool = False    # it still persisted at the lowest grid speed
    path: list = field(default_factory=list)   # (speed, persisted) in the order run


def first_shimmy(results: list[dict]) -> int | None:
    for i, r in enumerate(results):
        if r.get("shimmy") is True:
            return i
    return None


def refine_occurrence(engine: SweepEngine, speeds: list[float], grid_results: list[list[dict]],
                      make_task, resolution: float) -> list[Occurrence]:
    """Occurrence speed of each design, refined to ``resolution`` [m/s].

    ``grid_results[d][i]`` is design d at ``speeds[i]``; ``make_task(d, v)`` the point of
    design d at speed v (with the standard hit).
    """
    occ = []
    for res in grid_results:
        i = first_shimmy(res)
        if i is None:
            occ.append(Occurrence())
        elif i == 0:
            occ.append(Occurrence(speed=speeds[0], below=None, below_grid=True, result=res[0]))
        else:
            occ.append(Occurrence(speed=speeds[i], below=speeds[i - 1], result=res[i]))
    while True:
        active = [d for d, o in enumerate(occ) if o.below is not None
                  and o.speed - o.below > resolution * (1 + 1e-9)]
        if not active:
            return occ
        tasks, where = [], []
        for d in active:
            o = occ[d]
            v = 0.5 * (o.below + o.speed)
            tasks.append(make_task(d, v))
            where.append((d, v))
        out = engine.run(tasks, phase="refine")
        by_design: dict[int, list[tuple[float, dict]]] = {}
        for (d, v), r in zip(where, out):
            by_design.setdefault(d, []).append((v, r))
        for d, pts in by_design.items():
            o = occ[d]
            o.points += len(pts)
            for v, r in sorted(pts, key=lambda p: p[0]):
                if r.get("shimmy") is True:
                    o.speed, o.result = v, r
                    break
                o.below = v


START_ABOVE = 1.1   # the down-sweep starts on a shimmy this far above the occurrence speed


def down_sweep(engine: SweepEngine, speeds: list[float], grid_results: list[list[dict]],
               occurrences: list[Occurrence], make_task, resolution: float
               ) -> list[Persistence]:
    """Sweep down through each design's shimmy with the state carried over.

    The sweep starts from the end state of the grid point at the lowest grid speed at
    least ``START_ABOVE`` times the occurrence speed that shimmied (the shimmy is fully
    developed there; else the highest grid speed with shimmy), then runs every lower grid
    speed in turn with no hit, from the end state of the run before, until the vibration
    dies; the last step is bisected to ``resolution``. ``make_task(d, v, z0)`` is the
    point of design d at speed v starting from state z0 with no hit.
    """
    state = {}
    out = [Persistence() for _ in occurrences]
    for d, o in enumerate(occurrences):
        if o.speed is None or o.below_grid:
            continue
        above = [i for i, (v, r) in enumerate(zip(speeds, grid_results[d]))
                 if v >= o.speed - 1e-12 and r.get("shimmy") is True
                 and r.get("z_end") is not None]
        if not above:
            continue
        well = [i for i in above if speeds[i] >= START_ABOVE * o.speed]
        i0 = well[0] if well else above[-1]
        lower = [v for v in speeds[:i0]]
        if not lower:
            continue
        out[d].speed = speeds[i0]
        out[d].path.append((speeds[i0], True))
        # mode "step": walk down the grid; mode "bisect": narrow [a, b] (b persisted).
        state[d] = {"mode": "step", "z": grid_results[d][i0]["z_end"], "next": lower.pop(),
                    "b": speeds[i0], "a": None, "grid": lower}
    while state:
        tasks, order = [], []
        for d, s in state.items():
            v = s["next"] if s["mode"] == "step" else 0.5 * (s["a"] + s["b"])
            tasks.append(make_task(d, v, s["z"]))
            order.append((d, v))
        results = engine.run(tasks, phase="bistability")
        for (d, v), r in zip(order, results):
            s, p = state[d], out[d]
            kept = r.get("shimmy") is True and r.get("z_end") is not None
            p.path.append((v, kept))
            if kept:
                s["z"], s["b"] = r["z_end"], v
                p.speed = v
            else:
                s["a"] = v
                p.dies_at = v
            if s["mode"] == "step":
                if kept:
                    if s["grid"]:
                        s["next"] = s["grid"].pop()
                        continue
                    p.at_grid_bottom = True
                    del state[d]
                    continue
                s["mode"] = "bisect"
            if s["b"] - s["a"] <= resolution * (1 + 1e-9):
                del state[d]
    return out


def hit_size_bands(speeds: list[float], results_by_peak: dict[float, list[dict]]) -> list[dict]:
    """Speeds where a smaller hit decays but a larger one shimmies (one design group).

    ``results_by_peak[peak][i]`` is the point at ``speeds[i]`` hit with that peak force.
    Returns one entry per bistable speed: the speed, the largest peak that decayed below
    the smallest that shimmied.
    """
    peaks = sorted(results_by_peak, key=abs)
    rows = []
    for i, v in enumerate(speeds):
        verdicts = [(p, results_by_peak[p][i].get("shimmy") is True) for p in peaks]
        shim = [p for p, s in verdicts if s]
        if not shim:
            continue
        small_decay = [p for p, s in verdicts if not s and abs(p) < abs(shim[0])]
        if small_decay:
            rows.append({"speed_mps": v, "decays_at_peak_n": small_decay[-1],
                         "shimmies_at_peak_n": shim[0]})
    return rows
