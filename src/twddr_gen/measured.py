"""``python -m twddr_gen.measured``: the README's measured tables, made from runs.

The README quotes closed-loop results; a number typed by hand goes stale the moment the
code changes. This command runs every Section 7 scenario with each shipped profile
(seed 0 of each profile, as ``make demo``) and writes the table between the README's
markers ``<!-- measured:closed-loop:begin -->`` and ``<!-- measured:closed-loop:end -->``.
``tests/test_measured.py`` reruns the same runs and fails when the README's table differs,
so the README cannot quote a number no run gave.

Usage::

    python -m twddr_gen.measured [--readme README.md] [--check]

``--check`` writes nothing and exits 1 when the README's table is stale.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence

from ._cli import Parser, UsageError, fail
from .config.profiles import BUILTIN_PROFILES, load_profile
from .sim.metrics import compute_metrics
from .sim.scenarios import SCENARIO_IDS, build_scenario, run_scenario

__all__ = ["BEGIN", "END", "closed_loop_rows", "closed_loop_table", "replace_block", "main"]

PROG = "python -m twddr_gen.measured"
BEGIN = "<!-- measured:closed-loop:begin (python -m twddr_gen.measured; do not edit) -->"
END = "<!-- measured:closed-loop:end -->"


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


def replace_block(text: str, block: list[str]) -> str:
    """``text`` with the lines between :data:`BEGIN` and :data:`END` replaced by ``block``."""
    if BEGIN not in text or END not in text:
        raise UsageError(f"the README has no block {BEGIN!r} ... {END!r}; add the two marker lines")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n" + "\n".join(block) + "\n" + END + tail


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 done or current, 1 stale with --check, 2 bad input)."""
    p = Parser(prog=PROG, description="Write the README's measured closed-loop table from fresh runs.")
    p.add_argument("--readme", default="README.md", metavar="FILE", help="the README to update (default README.md)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if the table is stale")
    try:
        args = p.parse_args(argv)
        path = Path(args.readme)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"--readme {path}: cannot read ({exc.strerror}); check the path") from None
        replace_block(text, [])  # markers present?
    except UsageError as exc:
        return fail(PROG, str(exc))
    results = {name: closed_loop_rows(name) for name in BUILTIN_PROFILES}
    new = replace_block(text, closed_loop_table(results))
    if args.check:
        if new != text:
            print(f"{PROG}: {path}'s measured table is stale; run: {PROG} --readme {path}", file=sys.stderr)
            return 1
        print(f"{path}: measured table is current")
        return 0
    if new != text:
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(new, encoding="utf-8")
        tmp.replace(path)
    print(f"wrote the measured table of {path} ({len(SCENARIO_IDS) * len(results)} runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
