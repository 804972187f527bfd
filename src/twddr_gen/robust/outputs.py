"""What a study writes: runs.csv, summary.json, report.md, parameter files and PNGs.

Everything goes into ``--out DIR`` at once (:func:`twddr_gen.core.output.output_folder`): an
interrupted or failed study leaves the old folder as it was.

- ``runs.csv``: one row per run (:func:`twddr_gen.closedloop.study.run_one`), columns in a fixed
  order: ``scenario, run, seed``, the sampled values, ``fell, held, wheel_lifted,
  wheel_slipped``, the metrics, ``wall_s, realtime_factor``. Empty cell: not defined for
  that run (``held`` outside 7.3, a settling time that never came).
- ``summary.json``: :func:`twddr_gen.closedloop.study.summarize` per scenario, and ``"study"``.
- ``report.md``: a table per scenario, the worst runs with the command that replays each
  (``params/<scenario>_<run>.toml`` holds a sampled robot), and the figures.
- ``rates.png`` (rates with their 95 % intervals), ``hist_<metric>.png`` (the metric's
  distribution per scenario), ``sensitivity.png`` (which parameter's range moves the
  upright rate most).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..core.output import output_folder
from ..params import Motor, Params
from ..core.schema import toml_lines
from ..closedloop.scenarios import SCENARIO_IDS
from ..closedloop.study import Run

__all__ = ["FIXED_COLUMNS", "HIST_METRICS", "columns", "write_study"]

#: Columns after the identity and sampled values, before the metrics.
FIXED_COLUMNS: tuple[str, ...] = ("fell", "held", "wheel_lifted", "wheel_slipped")
#: Metrics drawn as histograms (where the scenarios have them).
HIST_METRICS: tuple[str, ...] = ("max_abs_alpha_rad", "max_torque_Nm", "final_distance_m")
_TIMING = ("wall_s", "realtime_factor")
#: Worst runs listed per scenario in the report.
WORST = 3


def columns(rows: Sequence[dict[str, Any]], sampled: Sequence[str]) -> list[str]:
    """The runs.csv header: identity, sampled values, outcome, metrics (first seen), timing."""
    head = ["scenario", "run", "seed", *sampled, *FIXED_COLUMNS]
    metrics: list[str] = []
    for row in rows:
        for key in row:
            if key not in head and key not in metrics and key not in _TIMING:
                metrics.append(key)
    return head + metrics + list(_TIMING)


def _cell(v: Any) -> Any:
    return "" if v is None else v


def _fmt_rate(entry: dict[str, Any], key: str) -> str:
    if key not in entry:
        return "-"
    lo, hi = entry[key.replace("_rate", "_ci95")]
    return f"{100 * entry[key]:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)


def _rates_png(summary: dict[str, Any], path: Path) -> None:
    ids = [s for s in SCENARIO_IDS if s in summary]
    fig = Figure(figsize=(max(6.0, 1.0 * len(ids) + 2), 4.2), layout="constrained")
    ax = fig.add_subplot()
    x = np.arange(len(ids))
    for k, (key, label, colour) in enumerate((("upright_rate", "upright", "tab:blue"),
                                              ("valid_rate", "valid (no lift, no slip)", "tab:orange"),
                                              ("held_rate", "target held (7.3)", "tab:green"))):
        xs, ys, lo, hi = [], [], [], []
        for i, sc in enumerate(ids):
            e = summary[sc]
            if key in e:
                ci = e[key.replace("_rate", "_ci95")]
                xs.append(x[i] + (k - 1) * 0.27)
                ys.append(100 * e[key])
                lo.append(100 * (e[key] - ci[0]))
                hi.append(100 * (ci[1] - e[key]))
        if xs:
            ax.bar(xs, ys, width=0.25, color=colour, label=label, yerr=[lo, hi], capsize=3)
    ax.set_xticks(x, ids)
    ax.set_ylim(0, 105)
    ax.set_ylabel("rate [%] (bars: 95 % Wilson interval)")
    ax.set_xlabel("scenario")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def _hist_png(rows: Sequence[dict[str, Any]], metric: str, unit: str, path: Path) -> bool:
    data = {}
    for sc in SCENARIO_IDS:
        vals = [r[metric] for r in rows if r["scenario"] == sc and isinstance(r.get(metric), (int, float))
                and not isinstance(r.get(metric), bool) and math.isfinite(r[metric])]
        if vals:
            data[sc] = vals
    if not data:
        return False
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    for sc, vals in data.items():
        ax.hist(vals, bins=30, histtype="step", label=sc)
    ax.set_xlabel(f"{metric} [{unit}]")
    ax.set_ylabel("runs")
    ax.legend(fontsize=8)
    _save(fig, path)
    return True


def sensitivity(rows: Sequence[dict[str, Any]], sampled: Sequence[str]) -> dict[str, dict[str, float]]:
    """Per scenario and sampled parameter: upright rate in the top third of the parameter's
    draws minus that in the bottom third (percentage points). The largest magnitude is the
    parameter whose range moves the outcome most."""
    out: dict[str, dict[str, float]] = {}
    for sc in SCENARIO_IDS:
        rs = [r for r in rows if r["scenario"] == sc]
        if len(rs) < 6:
            continue
        out[sc] = {}
        for name in sampled:
            vals = np.array([r[name] for r in rs], dtype=float)
            up = np.array([not r["fell"] for r in rs], dtype=float)
            lo, hi = np.quantile(vals, [1 / 3, 2 / 3])
            bottom, top = up[vals <= lo], up[vals >= hi]
            if bottom.size and top.size:
                out[sc][name] = round(100.0 * (float(top.mean()) - float(bottom.mean())), 1)
    return out


def _sensitivity_png(sens: dict[str, dict[str, float]], sampled: Sequence[str], path: Path) -> None:
    ids = list(sens)
    grid = np.array([[sens[sc].get(n, 0.0) for n in sampled] for sc in ids])
    fig = Figure(figsize=(max(6.0, 0.7 * len(sampled) + 3), max(3.0, 0.45 * len(ids) + 1.5)), layout="constrained")
    ax = fig.add_subplot()
    lim = max(1.0, float(np.abs(grid).max()) if grid.size else 1.0)
    im = ax.imshow(grid, cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
    ax.set_xticks(range(len(sampled)), list(sampled))
    ax.set_yticks(range(len(ids)), ids)
    ax.set_xlabel("sampled parameter")
    ax.set_ylabel("scenario")
    for i in range(len(ids)):
        for j in range(len(sampled)):
            ax.text(j, i, f"{grid[i, j]:+.0f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="upright rate: top - bottom third [points]")
    _save(fig, path)


def _replay(row: dict[str, Any], profile_arg: str, params_file: str | None, plant: str = "rolling") -> str:
    cmd = f"python -m twddr_gen.simulate {row['scenario']} --profile {profile_arg} --seed {row['seed']}"
    return cmd + (f" --params {params_file}" if params_file else "") + (f" --plant {plant}" if plant != "rolling" else "")


def _worst(rows: Sequence[dict[str, Any]], sc: str) -> list[dict[str, Any]]:
    rs = [r for r in rows if r["scenario"] == sc]
    return sorted(rs, key=lambda r: (not r["fell"], r["held"] is not False, not (r["wheel_lifted"] or r["wheel_slipped"]),
                                     -(r.get("max_abs_alpha_rad") or 0.0), r["run"]))[:WORST]


def write_study(out_dir: str | Path, runs: Sequence[Run], rows: Sequence[dict[str, Any]],
                summary: dict[str, Any], *, sampled: Sequence[str], profile_arg: str,
                title: str, plant: str = "rolling", motor: Motor | None = None,
                params_arg: str | None = None) -> list[Path]:
    """Write every output of a study into ``out_dir`` at once; returns the files written.

    ``params_arg`` is the nominal robot's file (the replay of an unsampled run names it);
    a sampled robot's file carries ``motor`` as its ``[motor]`` table.
    """
    by_key = {(r.scenario, r.run): r for r in runs}
    sens = sensitivity(rows, sampled) if sampled else {}
    written: list[Path] = []
    with output_folder(out_dir, keep_others=True) as tmp:
        cols = columns(rows, sampled)
        with open(tmp / "runs.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            for row in rows:
                w.writerow({c: _cell(row.get(c)) for c in cols})
        (tmp / "summary.json").write_text(json.dumps({**summary, "sensitivity": sens}, indent=2) + "\n",
                                          encoding="utf-8")
        lines = [f"# {title}", "", "Rates with their 95 % Wilson intervals; `valid`: upright with no wheel "
                 "lifting or slipping anywhere in the run (where the rolling model's verdict can be trusted). "
                 "Each row of runs.csv replays with the command beside the worst runs below.", "",
                 "| scenario | runs | upright | valid | target held | max abs alpha p50 / p95 [rad] |",
                 "|---|---|---|---|---|---|"]
        for sc in SCENARIO_IDS:
            if sc not in summary:
                continue
            e = summary[sc]
            pa = e["percentiles"].get("max_abs_alpha_rad", {})
            lines.append(f"| {sc} | {e['runs']} | {_fmt_rate(e, 'upright_rate')} | {_fmt_rate(e, 'valid_rate')} | "
                         f"{_fmt_rate(e, 'held_rate')} | {pa.get('p50', '-')} / {pa.get('p95', '-')} |")
        lines += ["", "## Worst runs (falls first, then targets not held, then runs with a wheel lifting or "
                  "slipping, then the largest lean)", ""]
        (tmp / "params").mkdir()
        for sc in SCENARIO_IDS:
            if sc not in summary:
                continue
            for row in _worst(rows, sc):
                params_file = params_arg
                run = by_key[(sc, row["run"])]
                if run.sampled:
                    params_file = f"params/{sc}_{row['run']}.toml"
                    (tmp / params_file).write_text(_params_toml(run.params, motor), encoding="utf-8")
                what = ("fell" if row["fell"] else "target not held" if row["held"] is False else
                        "a wheel lifts or slips" if row["wheel_lifted"] or row["wheel_slipped"] else "upright")
                what += f", max abs alpha {row.get('max_abs_alpha_rad')} rad"
                lines.append(f"- {sc} run {row['run']}: {what}: `{_replay(row, profile_arg, params_file, plant)}`")
        lines += ["", "## Figures", "", "![rates](rates.png)", ""]
        _rates_png(summary, tmp / "rates.png")
        for metric, unit in zip(HIST_METRICS, ("rad", "N m", "m")):
            if _hist_png(rows, metric, unit, tmp / f"hist_{metric}.png"):
                lines += [f"![{metric}](hist_{metric}.png)", ""]
        if sens:
            _sensitivity_png(sens, sampled, tmp / "sensitivity.png")
            lines += ["Sensitivity: the upright rate in the top third of each parameter's draws minus that "
                      "in the bottom third, in percentage points.", "", "![sensitivity](sensitivity.png)", ""]
        s = summary["study"]
        lines += [f"Study: {s['runs']} runs in {s['wall_s']:.2f} s on {s['workers']} workers ({s['scheduler']}), "
                  f"study seed {s['seed']}, uncertainty: {s['uncertainty']}.", ""]
        (tmp / "report.md").write_text("\n".join(lines), encoding="utf-8")
        written = sorted(p.relative_to(tmp) for p in tmp.rglob("*") if p.is_file())
    return [Path(out_dir) / p for p in written]


def _params_toml(p: Params, motor: Motor | None = None) -> str:
    lines = toml_lines(p) + ([] if motor is None else ["", *toml_lines(motor, "motor")])
    return "# a sampled robot of a twddr-gen study (python -m twddr_gen.params checks it)\n" + \
        "\n".join(lines) + "\n"
