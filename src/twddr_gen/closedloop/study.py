r"""Monte-Carlo studies of the closed loop: runs planned from one seed, executed anywhere.

A study is a set of runs: scenarios x run indices, where run ``i`` of every scenario
has the same disturbance seed and the same sampled robot (common random numbers, so that
scenarios compare on equal draws). Both derive from the study seed and the index alone
(:func:`plan_runs`, ``numpy.random.SeedSequence(study_seed, spawn_key=(i, stream))``),
so that a study gives the same rows whatever the number of workers, the chunking or the
order in which chunks finish. The disturbance seed is a plain integer that
``python -m twddr_gen.simulate --seed`` accepts: every row can be replayed.

This module plans and runs (:func:`run_chunk` is what a worker executes); it neither
schedules (the ``robust`` command does, on Dask) nor writes files. :func:`summarize` turns
rows into rates with Wilson intervals and metric percentiles.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from ..config.settings import SimSettings
from ..config.uncertainty import MOMENT_NAMES, Uncertainty
from ..controllers.estimators import KalmanGain
from ..params import PARAM_NAMES, Motor, Params
from . import cloop
from .metrics import compute_metrics
from .scenarios import SCENARIO_IDS, STATIONARY_TARGETS, build_scenario, run_scenario, run_scenarios

__all__ = [
    "DISTURBANCE_STREAM",
    "PARAMS_STREAM",
    "Run",
    "plan_runs",
    "run_one",
    "run_chunk",
    "run_chunk_python_loop",
    "BATCH_STEPS",
    "chunks",
    "wilson_interval",
    "summarize",
]

#: ``spawn_key`` streams of a run: its disturbance seed, and its robot's draw.
DISTURBANCE_STREAM, PARAMS_STREAM = 0, 1
#: Row columns that are not metrics (identity, sampled robot, timing, settings).
_NOT_METRICS = frozenset(("run", "seed", "wall_s", "realtime_factor", "mu") + PARAM_NAMES + MOMENT_NAMES)
#: Control steps of the runs that go to the compiled loop together: about 10 MB of logs (0.2 kB a
#: step), whose memory the next batch reuses (:func:`~.cloop.recycling`: pages already mapped).
BATCH_STEPS = 50_000
#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054


@dataclass(frozen=True)
class Run:
    """One run of a study: which scenario, which index, its disturbance seed and robot.

    ``sampled`` holds the drawn values by name (empty without uncertainty); ``params`` is
    the robot they make.
    """

    scenario: str
    run: int
    seed: int
    params: Params
    sampled: dict[str, float] = field(default_factory=dict)


def plan_runs(scenarios: Sequence[str], n_runs: int, study_seed: int, uncertainty: Uncertainty,
              nominal: Params) -> list[Run]:
    """Every run of a study, in order (scenario, then index).

    Parameters
    ----------
    scenarios : sequence of str
        Ids of :data:`~twddr_gen.closedloop.scenarios.SCENARIO_IDS`.
    n_runs : int
        Runs per scenario (>= 1).
    study_seed : int
        The study's seed (>= 0).
    uncertainty : Uncertainty
        The robot's distributions (:data:`~twddr_gen.config.uncertainty.NO_UNCERTAINTY`
        for the nominal robot in every run).
    nominal : Params
        The robot the relative ranges are about.
    """
    if n_runs < 1:
        raise ValueError(f"n_runs = {n_runs} must be >= 1")
    draws = []
    for i in range(n_runs):
        seed = int(np.random.SeedSequence(study_seed, spawn_key=(i, DISTURBANCE_STREAM)).generate_state(1)[0])
        rng = np.random.default_rng(np.random.SeedSequence(study_seed, spawn_key=(i, PARAMS_STREAM)))
        params, sampled = uncertainty.sample(nominal, rng)
        draws.append((seed, params, sampled))
    return [Run(sc, i, seed, params, sampled) for sc in scenarios for i, (seed, params, sampled) in enumerate(draws)]


def run_one(run: Run, settings: SimSettings, plant: str = "rolling", motor: Motor | None = None,
            kalman: KalmanGain | None = None, c_loop: bool | None = None) -> dict[str, Any]:
    """Simulate one run; its row: identity, sampled values, outcome, metrics, timing.

    The metrics are those of ``metrics.json`` (:func:`~twddr_gen.closedloop.metrics.compute_metrics`),
    under the same names and rounded the same way. ``plant``: ``"rolling"`` (the derived
    model) or ``"mujoco"`` (contacts, :mod:`.contact`); ``motor``: the wheels driven through
    these DC motors (the robot file's ``[motor]`` table; the uncertainty samples the body only);
    ``kalman``: the filter of an estimator ``"kalman"``, designed on the nominal robot (every
    sampled robot runs the same firmware); ``c_loop``: as :func:`~.scenarios.run_scenario`'s
    (False: the Python loop, the reference).
    """
    s = settings.replace(seed=run.seed)
    sc = build_scenario(run.scenario, s)
    t0 = time.perf_counter()
    traj = run_scenario(sc, s, run.params, plant=plant, motor=motor, kalman=kalman, c_loop=c_loop)
    return _row(run, sc, traj, s, t0, 0.0)


def run_chunk_python_loop(runs: Sequence[Run], settings: SimSettings) -> list[dict[str, Any]]:
    """:func:`run_chunk` with every run in the Python loop (the reference; one run at a time),
    for a study's time and rows beside the compiled loop's (``make bench-robust``)."""
    return [run_one(r, settings, c_loop=False) for r in runs]


def _row(run: Run, sc: Any, traj: Any, s: SimSettings, t0: float, spent_s: float) -> dict[str, Any]:
    """A run's row from its trajectory; ``wall_s`` is ``spent_s`` plus the time since ``t0``."""
    entry = compute_metrics(sc, traj, s)
    m = entry["metrics"]
    row: dict[str, Any] = {"scenario": run.scenario, "run": run.run, "seed": run.seed}
    row.update(run.sampled)
    row["fell"] = bool(entry["fell"])
    row["held"] = bool(m.get("target_held")) if run.scenario in STATIONARY_TARGETS else None
    row["wheel_lifted"] = bool(m.get("wheel_lifted"))
    row["wheel_slipped"] = bool(m.get("wheel_slipped"))
    for key, value in m.items():
        # every metric under its metrics.json name, except the definition texts
        if key not in row and not (isinstance(value, str) and (key.endswith("_band") or key == "normal_load")):
            row[key] = value
    wall = spent_s + time.perf_counter() - t0
    row["wall_s"] = round(wall, 5)
    row["realtime_factor"] = round(traj.simulated_s / wall, 1) if wall > 0 else None
    return row


def run_chunk(runs: Sequence[Run], settings: SimSettings, plant: str = "rolling",
              motor: Motor | None = None, kalman: KalmanGain | None = None) -> list[dict[str, Any]]:
    """The rows of a chunk of runs, in order (what one task on a worker does), on ``plant``,
    driven through ``motor`` when given, ``kalman`` as :func:`run_one`.

    On the rolling plant the chunk's runs go to the compiled loop in batch calls of at most
    :data:`BATCH_STEPS` control steps together (:func:`~.scenarios.run_scenarios`; a batch
    holds every log of its runs at once, about 0.2 kB a step, in the memory the batch before
    used: ``cloop.recycling``), the rows :func:`run_one`'s,
    each ``wall_s`` the run's own setup, metrics and share of its batch call.
    """
    if plant != "rolling":
        return [run_one(r, settings, plant, motor, kalman) for r in runs]
    rows: list[dict[str, Any]] = []
    batch: list[tuple[Run, Any, SimSettings, float]] = []
    steps = 0
    with cloop.recycling() as memory:  # each batch's logs in the memory of the one before
        for i, r in enumerate(runs):
            t0 = time.perf_counter()
            s = settings.replace(seed=r.seed)
            sc = build_scenario(r.scenario, s)
            batch.append((r, sc, s, time.perf_counter() - t0))
            steps += int(sc.duration_s / s.sample_time_s) + 1
            if steps >= BATCH_STEPS or i == len(runs) - 1:
                trajs = run_scenarios([(sc, s, r.params) for r, sc, s, _ in batch], motor, kalman)
                rows += [_row(r, sc, traj, s, time.perf_counter(), spent + traj.wall_s)
                         for (r, sc, s, spent), traj in zip(batch, trajs)]
                del trajs  # the rows hold numbers only: the batch's arrays may be reused
                memory.release()
                batch, steps = [], 0
    return rows


def chunks(runs: Sequence[Run], size: int) -> list[list[Run]]:
    """``runs`` in consecutive chunks of at most ``size``."""
    size = max(1, int(size))
    return [list(runs[i:i + size]) for i in range(0, len(runs), size)]


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    r"""Wilson score interval of a binomial proportion (95 % by default).

    .. math::

        \frac{\hat p + \frac{z^2}{2n} \pm z\sqrt{\frac{\hat p(1-\hat p)}{n} + \frac{z^2}{4n^2}}}
             {1 + \frac{z^2}{n}}

    Unlike the normal approximation it stays inside [0, 1] and is honest at rates near 0
    or 1 (E. B. Wilson, JASA 22 (1927) 209-212).
    """
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _rate(flags: Iterable[bool]) -> tuple[float, list[float], int]:
    f = list(flags)
    k, n = sum(bool(x) for x in f), len(f)
    lo, hi = wilson_interval(k, n)
    return (k / n if n else math.nan), [round(lo, 4), round(hi, 4)], k


def summarize(rows: Sequence[dict[str, Any]], metric_names: Sequence[str] = ()) -> dict[str, dict[str, Any]]:
    """Per scenario: run count, upright / valid / held rates with Wilson 95 % intervals,
    and the 5/50/95th percentiles of each numeric metric.

    ``valid`` is upright with no wheel lifting or slipping anywhere in the run: where the
    rolling model's verdict can be trusted.
    """
    out: dict[str, dict[str, Any]] = {}
    order = [s for s in SCENARIO_IDS if any(r["scenario"] == s for r in rows)]
    for sc in order:
        rs = [r for r in rows if r["scenario"] == sc]
        upright, up_ci, _ = _rate(not r["fell"] for r in rs)
        valid, valid_ci, _ = _rate(not (r["fell"] or r["wheel_lifted"] or r["wheel_slipped"]) for r in rs)
        entry: dict[str, Any] = {"runs": len(rs), "upright_rate": round(upright, 4), "upright_ci95": up_ci,
                                 "valid_rate": round(valid, 4), "valid_ci95": valid_ci}
        if sc in STATIONARY_TARGETS:
            held, held_ci, _ = _rate(bool(r["held"]) for r in rs)
            entry.update(held_rate=round(held, 4), held_ci95=held_ci)
        pct: dict[str, dict[str, float]] = {}
        names = metric_names or sorted({k for r in rs for k, v in r.items()
                                        if isinstance(v, (int, float)) and not isinstance(v, bool)
                                        and k not in _NOT_METRICS})
        for name in names:
            vals = np.array([r[name] for r in rs if isinstance(r.get(name), (int, float))
                             and not isinstance(r.get(name), bool) and math.isfinite(r[name])], dtype=float)
            if vals.size:
                p5, p50, p95 = np.percentile(vals, [5, 50, 95])
                pct[name] = {"p5": float(f"{p5:.4g}"), "p50": float(f"{p50:.4g}"), "p95": float(f"{p95:.4g}")}
        entry["percentiles"] = pct
        out[sc] = entry
    return out
