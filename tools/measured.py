"""``python -m tools.measured``: the manual's measured tables (docs/simulation.md), made from runs.

The README quotes closed-loop results; a number typed by hand goes stale the moment the
code changes. This command makes the README's two measured tables from runs and writes
each between its markers:

* ``closed-loop``: every Section 7 scenario with each shipped profile (seed 0 of each
  profile, as ``make demo``);
* ``limits-map``: the limits map of the ``recommended`` profile at the torque limits
  :data:`README_TORQUE_LIMITS_NM` (the map ``make demo`` draws).

``tests/test_measured.py`` reruns the same runs and fails when a table differs, so the
README cannot quote a number no run gave.

Usage::

    python -m tools.measured [--readme docs/simulation.md] [--check]

``--check`` writes nothing and exits 1 when a table of the README is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence

from twddr_gen.core.cli import Parser, UsageError, fail
from twddr_gen.config.profiles import load_profile
from twddr_gen.closedloop.impulse import CRITERIA, KINDS
from twddr_gen.closedloop.limits import LimitsMap, limits_map
from twddr_gen.closedloop.metrics import compute_metrics
from twddr_gen.closedloop.scenarios import SCENARIO_IDS, build_scenario, run_scenario

#: The profiles of the README's closed-loop table: those on Table 1's robot (the `realistic`
#: profile drives its own motor robot; the README gives its currents in a table of its own).
TABLE1_PROFILES: tuple[str, ...] = ("paper", "recommended")

__all__ = ["README_TORQUE_LIMITS_NM", "markers", "closed_loop_rows", "closed_loop_table", "limits_table",
           "measured_blocks", "replace_block", "main"]

PROG = "python -m tools.measured"
#: The torque limits of the README's limits map [N m per wheel] (None: no limit), as ``make demo``.
README_TORQUE_LIMITS_NM: tuple[float | None, ...] = (2.0, 5.0, 10.0, 20.0, 40.0, 80.0, 160.0, None)
_CRITERION_TEXT = {"upright": "upright", "grounded": "upright, no wheel lifts", "grip": "no lift and no slip"}


def markers(name: str) -> tuple[str, str]:
    """The begin and end marker lines of the README block ``name``."""
    return (f"<!-- measured:{name}:begin (python -m tools.measured; do not edit) -->",
            f"<!-- measured:{name}:end -->")


def _g(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{float(x):.{digits}g}"


def closed_loop_rows(profile_name: str) -> list[tuple[str, dict[str, Any]]]:
    """``(scenario id, metrics.json entry)`` for every scenario under a profile (seed 0)."""
    profile = load_profile(profile_name)
    rows = []
    for rid in SCENARIO_IDS:
        sc = build_scenario(rid, profile.settings)
        traj = run_scenario(sc, profile.settings)
        rows.append((rid, compute_metrics(sc, traj, profile.settings)))
    return rows


def closed_loop_table(results: dict[str, list[tuple[str, dict[str, Any]]]]) -> list[str]:
    """Markdown rows: one per (scenario, profile), the figures the README discusses."""
    lines = [
        "| run | profile | outcome | max abs alpha [rad] | settling / recovery [s] | final distance [m] | "
        "max wheel torque [N m] | min normal load [N] | slip / lift |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rid in SCENARIO_IDS:
        for name, rows in results.items():
            entry = dict(rows)[rid]
            m = entry["metrics"]
            if not entry["fell"]:
                settle = m.get("settling_time_s", m.get("recovery_time_s"))
                slip = "/".join(w for w, k in (("slip", "wheel_slipped"), ("lift", "wheel_lifted")) if m.get(k))
                lines.append(f"| {rid} | {name} | upright | {_g(m.get('max_abs_alpha_rad'))} | {_g(settle)} | "
                             f"{_g(m.get('final_distance_m'))} | {_g(m.get('max_torque_Nm'))} | "
                             f"{_g(m.get('min_normal_load_N'))} | {slip or 'none'} |")
                continue
            t = _g(entry.get("fall_time_s"))
            outcome = (f"diverges (state overflows at {t} s)" if entry.get("end_reason") == "non-finite"
                       else f"falls (abs alpha > pi/2 at {t} s)")
            lines.append(f"| {rid} | {name} | {outcome} | - | - | - | - | - | - |")
    return lines


def limits_table(result: LimitsMap) -> list[str]:
    """Markdown: one column per torque limit, one row per impulse kind and survival criterion."""
    heads = ["none" if lim is None else f"{lim:g}" for lim in result.torque_limits_Nm]
    lines = ["| torque limit per wheel [N m] | " + " | ".join(heads) + " |",
             "|---|" + "---|" * len(heads)]
    for kind in KINDS:
        what, unit = ("force impulse", "N") if kind == "force" else ("yaw-torque impulse", "N m")
        for criterion in result.criteria:
            cells = [s.text for s in result.searches[(kind, criterion)]]
            lines.append(f"| {what}, {_CRITERION_TEXT[criterion]} [{unit}] | " + " | ".join(cells) + " |")
    return lines


def measured_blocks() -> dict[str, list[str]]:
    """Every README block, from fresh runs."""
    results = {name: closed_loop_rows(name) for name in TABLE1_PROFILES}
    settings = load_profile("recommended").settings
    lmap = limits_map(README_TORQUE_LIMITS_NM, settings, criteria=CRITERIA)
    return {"closed-loop": closed_loop_table(results), "limits-map": limits_table(lmap)}


def replace_block(text: str, name: str, block: list[str]) -> str:
    """``text`` with the lines between block ``name``'s markers replaced by ``block``."""
    begin, end = markers(name)
    if begin not in text or end not in text:
        raise UsageError(f"the README has no block {begin!r} ... {end!r}; add the two marker lines")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + begin + "\n" + "\n".join(block) + "\n" + end + tail


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 done or current, 1 stale with --check, 2 bad input)."""
    p = Parser(prog=PROG, description="Write the manual's measured tables from fresh runs.")
    p.add_argument("--readme", default="docs/simulation.md", metavar="FILE",
                   help="the page holding the tables (default docs/simulation.md)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if the table is stale")
    try:
        args = p.parse_args(argv)
        path = Path(args.readme)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"--readme {path}: cannot read ({exc.strerror}); check the path") from None
        for name in ("closed-loop", "limits-map"):
            replace_block(text, name, [])  # markers present?
    except UsageError as exc:
        return fail(PROG, str(exc))
    new = text
    for name, block in measured_blocks().items():
        new = replace_block(new, name, block)
    if args.check:
        if new != text:
            print(f"{PROG}: {path}'s measured tables are stale; run: {PROG} --readme {path}", file=sys.stderr)
            return 1
        print(f"{path}: measured tables are current")
        return 0
    if new != text:
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(new, encoding="utf-8")
        tmp.replace(path)
    print(f"wrote the measured tables of {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
