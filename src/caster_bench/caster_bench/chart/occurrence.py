"""Occurrence speed and bistability per design, from the sweep's points.

Occurrence speed (the paper's Sec. IV-B): the lowest roller speed at which the vibration
after the pendulum's hit continues for more than ten seconds. On the chart's speed grid
the first speed with shimmy brackets it with the speed before (no shimmy); the bracket is
then narrowed by bisection to the stated resolution, keeping each time the half that still
shimmies at its top. The reported occurrence speed is the lowest speed found to shimmy; the
speed below it (within the resolution) did not.

Bistability, found by sweeping the speed *down* with the state carried over: start on a
fully developed shimmy (the end state of the grid run at the lowest grid speed at least
``START_ABOVE`` times the first grid speed with shimmy), step down the grid speeds without
any new hit, each run starting from the end state of the previous one, until the vibration
dies out; then bisect between the last speed where it persisted (starting from that speed's
end state) and the first where it died. Between that lowest persisting speed and the
occurrence speed, straight running survives the standard hit but a shimmy, once started
(by a larger disturbance), goes on: the bistable band. (Sweeping *up* with the state
carried over is what the grid does, with a hit at every speed, from straight running.)
When the pendulum's peak force is one of the chart's axes, the speeds where a smaller hit
decays but a larger one shimmies are reported too (:func:`hit_size_bands`).

Both searches go in rounds: every round evaluates the next point of every open search of
every design at once, spread over the workers (:func:`run_searches`). The points tried
depend on the verdicts only, never on the number of workers or the executor, so every
executor gives the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .sweep import SweepEngine

START_ABOVE = 1.1   # the down-sweep starts on a shimmy this far above the first one


@dataclass
class Occurrence:
    """Occurrence speed of one design (None: no shimmy up to the highest speed tried)."""

    speed: float | None = None
    below: float | None = None      # highest speed known not to shimmy below it
    below_grid: bool = False        # the lowest grid speed already shimmies
    result: dict | None = None      # the point at `speed`
    points: int = 0                 # refinement points evaluated


@dataclass
class Persistence:
    """Lowest speed down to which a shimmy, carried down from above, persists."""

    speed: float | None = None      # lowest speed where it persisted (None: not searched)
    dies_at: float | None = None    # highest speed tried below it where it died
    at_grid_bottom: bool = False    # it still persisted at the lowest grid speed
    start: float | None = None      # grid speed the sweep started from
    path: list = field(default_factory=list)   # (speed, persisted) in the order run


def first_shimmy(results: list[dict]) -> int | None:
    for i, r in enumerate(results):
        if r.get("shimmy") is True:
            return i
    return None


class OccurrenceSearch:
    """Bisection of every design's bracket [last speed without, first with shimmy]."""

    phase = "refine"

    def __init__(self, speeds, grid_results, make_task, resolution):
        self.make_task, self.resolution = make_task, resolution
        self.out: list[Occurrence] = []
        for res in grid_results:
            i = first_shimmy(res)
            if i is None:
                self.out.append(Occurrence())
            elif i == 0:
                self.out.append(Occurrence(speed=speeds[0], below_grid=True, result=res[0]))
            else:
                self.out.append(Occurrence(speed=speeds[i], below=speeds[i - 1], result=res[i]))

    def next_points(self) -> list[tuple[int, float, object]]:
        pts = []
        for d, o in enumerate(self.out):
            if o.below is not None and o.speed - o.below > self.resolution * (1 + 1e-9):
                v = 0.5 * (o.below + o.speed)
                pts.append((d, v, self.make_task(d, v)))
        return pts

    def feed(self, d: int, v: float, r: dict) -> None:
        o = self.out[d]
        o.points += 1
        if r.get("shimmy") is True:
            o.speed, o.result = v, r
        else:
            o.below = v


class DownSweep:
    """Every design's shimmy carried down the speed grid, then bisected (module doc)."""

    phase = "bistability"

    def __init__(self, speeds, grid_results, make_task, resolution):
        self.make_task, self.resolution = make_task, resolution
        self.out = [Persistence() for _ in grid_results]
        self.state: dict[int, dict] = {}
        for d, res in enumerate(grid_results):
            i = first_shimmy(res)
            if i is None or i == 0:
                continue
            above = [j for j in range(i, len(speeds)) if res[j].get("shimmy") is True
                     and res[j].get("z_end") is not None]
            if not above:
                continue
            well = [j for j in above if speeds[j] >= START_ABOVE * speeds[i]]
            j0 = well[0] if well else above[-1]
            p = self.out[d]
            p.speed = p.start = speeds[j0]
            p.path.append((speeds[j0], True))
            # mode "step": walk down the grid; mode "bisect": narrow [a, b] (b persisted).
            self.state[d] = {"mode": "step", "z": res[j0]["z_end"], "b": speeds[j0],
                             "a": None, "grid": list(speeds[:j0])}

    def next_points(self):
        pts = []
        for d, s in self.state.items():
            v = s["grid"][-1] if s["mode"] == "step" else 0.5 * (s["a"] + s["b"])
            pts.append((d, v, self.make_task(d, v, s["z"])))
        return pts

    def feed(self, d: int, v: float, r: dict) -> None:
        s, p = self.state[d], self.out[d]
        kept = r.get("shimmy") is True and r.get("z_end") is not None
        p.path.append((v, kept))
        if kept:
            s["z"], s["b"], p.speed = r["z_end"], v, v
        else:
            s["a"], p.dies_at = v, v
        if s["mode"] == "step":
            s["grid"].pop()
            if kept:
                if not s["grid"]:
                    p.at_grid_bottom = True
                    del self.state[d]
                return
            s["mode"] = "bisect"
        if s["b"] - s["a"] <= self.resolution * (1 + 1e-9):
            del self.state[d]


def run_searches(engine: SweepEngine, searches: list) -> None:
    """Round after round, the next points of every search in one batch, until all end."""
    while True:
        batch = [(s, d, v, task) for s in searches for d, v, task in s.next_points()]
        if not batch:
            return
        results = engine.run([b[3] for b in batch], phase=[b[0].phase for b in batch])
        for (s, d, v, _), r in zip(batch, results):
            s.feed(d, v, r)


def hit_size_bands(speeds: list[float], results_by_peak: dict[float, list[dict]],
                   occurrence_by_peak: dict[float, float | None]) -> dict:
    """Where a smaller hit decays but a larger one shimmies, for one design group.

    ``results_by_peak[peak][i]`` is the point at ``speeds[i]`` hit with that peak force,
    ``occurrence_by_peak[peak]`` the refined occurrence speed for that hit. Returns the
    band between the lowest occurrence speed (of the hit that starts shimmy soonest) and
    the occurrence speed of the smallest hit, and the grid speeds where the verdicts show
    it (a smaller hit decayed, a larger one shimmied).
    """
    peaks = sorted(results_by_peak, key=abs)
    grid_rows = []
    for i, v in enumerate(speeds):
        verdicts = [(p, results_by_peak[p][i].get("shimmy") is True) for p in peaks]
        shim = [p for p, s in verdicts if s]
        if not shim:
            continue
        small_decay = [p for p, s in verdicts if not s and abs(p) < abs(shim[0])]
        if small_decay:
            grid_rows.append({"speed_mps": v, "decays_at_peak_n": small_decay[-1],
                              "shimmies_at_peak_n": shim[0]})
    occ = {p: occurrence_by_peak.get(p) for p in peaks}
    small = occ[peaks[0]]
    known = [(v, p) for p, v in occ.items() if v is not None]
    band = None
    if known:
        lo, p_lo = min(known)
        hi = small if small is not None else None
        if hi is None or lo < hi:
            band = {"from_mps": lo, "to_mps": hi, "large_peak_n": p_lo,
                    "small_peak_n": peaks[0]}
    return {"occurrence_by_peak": {str(p): v for p, v in occ.items()}, "band": band,
            "grid_speeds": grid_rows}
