r"""``python -m twddr_gen.robust roa``: the region of attraction's files, heat map and command.

The runs and what "recovered" means are :mod:`twddr_gen.closedloop.roa`
(:func:`~twddr_gen.closedloop.roa.region_of_attraction`). This module draws the two grids
(:func:`plot_roa`), writes ``roa.json`` and ``roa.png`` (:func:`write_roa`) and is the
``roa`` sub-command (:func:`roa_main`, called by ``python -m twddr_gen.robust`` with the
arguments after ``roa``)::

    python -m twddr_gen.robust roa [--profile P] [--params F] [--out DIR] [--grid N]

Bad input (an unknown option, a grid that is not an odd integer >= 3, a missing or
invalid profile or parameter file, an output path that cannot be a folder) is one line
on stderr and exit code 2, before any run and with nothing written.

The linear estimate
-------------------
The heat map draws the saturation estimate of :mod:`twddr_gen.closedloop.roa`: the line where
the initial pitch command reaches :math:`2\tau_{max}` (inside it the loop starts linear;
it is not a bound on the region). The linearized closed loop gives no boundary of its
own: without saturation a stable linear loop attracts every state, so its region of
attraction is the whole plane (and a loop that is unstable when sampled has none); the
profile without a torque limit (``paper``) therefore has no estimate drawn.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..core.errors import TwddrError
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import OutputError, check_output_folder, output_folder
from ..config.profiles import DEFAULT_PROFILE, load_profile, robot_for
from ..closedloop.roa import DEFAULT_GRID, RegionOfAttraction, check_grid, initial_pitch_command, region_of_attraction

__all__ = ["PROG", "JSON_NAME", "PNG_NAME", "DEFAULT_OUT", "plot_roa", "write_roa", "roa_main"]

PROG = "python -m twddr_gen.robust roa"
#: The finest ``--grid``: 2 grids of 201 x 201 are 80802 runs (the default's 2 x 21 x 21 take seconds).
MAX_GRID = 201
JSON_NAME = "roa.json"
PNG_NAME = "roa.png"
DEFAULT_OUT = "out/robust"

#: Cell classes of the heat map: 0 fell, 1 upright but not back within the band, 2 recovered.
_CMAP = ListedColormap(["#d9d9d9", "#fdd49e", "#41ab5d"])
_CLASS_LABELS = ("fell (|alpha| > pi/2)", "upright, not back within the band in time", "recovered")


def _edges(axis: np.ndarray) -> np.ndarray:
    """Cell edges of an equally spaced axis (for ``pcolormesh``)."""
    h = axis[1] - axis[0]
    return np.concatenate([axis - 0.5 * h, [axis[-1] + 0.5 * h]])


def plot_roa(result: RegionOfAttraction, path: str | Path) -> Path:
    r"""One PNG, two panels: the grids over :math:`(\alpha_0, \dot\alpha_0)` and :math:`(\alpha_0, v_0)`.

    Each cell is coloured recovered / upright but not back within the band / fell; the
    boundary of the recovered set is a black contour; a dot marks a recovered run in
    which a wheel lifted (the rolling model's verdict is void there). Where the profile
    has a torque limit, the saturation estimate (:func:`~twddr_gen.closedloop.roa.initial_pitch_command`
    :math:`= \pm 2\tau_{max}`) is a dashed line.
    """
    path = Path(path)
    s = result.settings
    fig = Figure(figsize=(12.0, 5.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    a = result.alpha0_rad
    panels = (
        (result.alpha_dot0_rad_s, result.recovered, result.fell, result.lifted,
         r"initial lean rate $\dot\alpha_0$ [rad/s]", r"$v_0 = 0$", "alpha_dot"),
        (result.v0_m_s, result.recovered_v0, result.fell_v0, result.lifted_v0,
         r"initial forward speed $v_0$ [m/s]", r"$\dot\alpha_0 = 0$", "v"),
    )
    for ax, (other, rec, fell, lifted, xlabel, rest, kind) in zip(axes, panels):
        cls = np.where(rec, 2, np.where(fell, 0, 1))
        # x: the other coordinate, y: alpha_0 (arrays are [i_alpha0][i_other])
        ax.pcolormesh(_edges(other), _edges(a), cls, cmap=_CMAP, vmin=-0.5, vmax=2.5, shading="flat")
        if rec.any() and not rec.all():
            ax.contour(other, a, rec.astype(float), levels=[0.5], colors="k", linewidths=1.6)
        ii, jj = np.nonzero(rec & lifted)
        if len(ii):
            ax.plot(other[jj], a[ii], ls="none", marker=".", ms=3, color="k", alpha=0.6)
        lim = result.torque_limit_Nm
        if lim is not None:
            xf = np.linspace(other[0], other[-1], 201)
            yf = np.linspace(a[0], a[-1], 201)
            X, Y = np.meshgrid(xf, yf)
            ts = s.sample_time_s
            u0 = (initial_pitch_command(s.gains, s.actuator, ts, Y, alpha_dot0_rad_s=X) if kind == "alpha_dot"
                  else initial_pitch_command(s.gains, s.actuator, ts, Y, v0_m_s=X))
            ax.contour(X, Y, np.abs(u0), levels=[2.0 * lim], colors="tab:blue", linestyles="--", linewidths=1.3)
        ax.axhline(0.0, color="k", lw=0.4, alpha=0.5)
        ax.axvline(0.0, color="k", lw=0.4, alpha=0.5)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(r"initial lean $\alpha_0$ [rad]")
        frac = rec.mean()
        ax.set_title(f"at rest otherwise ({rest}): {frac:.0%} of {rec.size} points recovered", fontsize=10)
    handles = [Patch(facecolor=_CMAP(i), edgecolor="k", lw=0.5, label=t) for i, t in enumerate(_CLASS_LABELS)]
    handles.append(Patch(facecolor="none", edgecolor="k", lw=1.6, label="boundary of the recovered set"))
    if result.torque_limit_Nm is not None:
        handles.append(Patch(facecolor="none", edgecolor="tab:blue", ls="--",
                             label=f"initial pitch command |u_0| = 2 tau_max = {2 * result.torque_limit_Nm:g} N m"))
    handles.append(Patch(facecolor="none", edgecolor="none", label="dot: recovered, a wheel lifted on the way"))
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    largest = result.largest_alpha0_recovered_rad
    lim_text = "no torque limit" if result.torque_limit_Nm is None else f"torque limit {result.torque_limit_Nm:g} N m"
    fig.suptitle(
        f"Region of attraction, profile {result.profile or '(unnamed)'} ({lim_text}; all loops, v_ref = 0, "
        f"yaw rate 0; no disturbance)\n{result.criteria.text}; largest alpha_0 recovered at rest: "
        + ("none" if largest is None else f"{largest:.3g} rad ({math.degrees(largest):.0f} deg)"),
        fontsize=10)
    fig.savefig(path, dpi=110)
    return path


def write_roa(result: RegionOfAttraction, out_dir: str | Path) -> list[Path]:
    """Write ``roa.json`` and ``roa.png`` into ``out_dir``, all at once.

    Through :func:`twddr_gen.core.output.output_folder` with ``keep_others=True``: the two
    files are made in a temporary folder beside ``out_dir``, which replaces ``out_dir``
    when both exist; the other files of ``out_dir`` (a study's) are kept. On any error
    ``out_dir`` is left as it was.

    Returns
    -------
    list of Path
        The two files, in ``out_dir``.

    Raises
    ------
    twddr_gen.core.output.OutputError
        ``out_dir`` cannot be a folder (raised before anything is written).
    """
    out = Path(out_dir)
    with output_folder(out, keep_others=True) as tmp:
        (tmp / JSON_NAME).write_text(json.dumps(result.as_dict(), indent=1, allow_nan=False) + "\n",
                                     encoding="utf-8")
        plot_roa(result, tmp / PNG_NAME)
    return [out / JSON_NAME, out / PNG_NAME]


# ---------------------------------------------------------------------------- CLI
def _parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Region of attraction of a profile's closed loop: grids over the initial "
                                      "lean and lean rate, and the initial lean and forward speed.")
    p.add_argument("--profile", default=DEFAULT_PROFILE, metavar="P",
                   help="paper (default: Table 1, no limits), recommended, or a profile TOML file")
    p.add_argument("--params", metavar="F", help="robot parameter TOML file (default: Table 1, r = 0.05 m)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default {DEFAULT_OUT}); its other files are kept")
    p.add_argument("--grid", default=str(DEFAULT_GRID), metavar="N",
                   help=f"points per axis, odd >= 3 (default {DEFAULT_GRID}: 2 grids of {DEFAULT_GRID} x {DEFAULT_GRID})")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def _grid(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"--grid {text!r} is not an integer; give an odd number of points per axis, e.g. "
                         f"{DEFAULT_GRID}") from None
    try:
        grid = check_grid(n)
    except ValueError:
        raise ValueError(f"--grid {n} must be an odd integer >= 3 (each axis runs through 0), e.g. "
                         f"{DEFAULT_GRID}") from None
    if grid > MAX_GRID:
        raise ValueError(f"--grid {n} is above {MAX_GRID} points per axis (2 grids of {n} x {n} = {2 * n * n} runs); "
                         f"give an odd number from 3 to {MAX_GRID}, e.g. {DEFAULT_GRID}")
    return grid


@command(PROG)
def roa_main(argv: Sequence[str] | None = None) -> int:
    """The ``roa`` sub-command; returns the exit code (2 and one line on stderr for bad input).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``roa`` (default ``sys.argv[1:]``).
    """
    try:
        args = _parser().parse_args(argv)
    except UsageError as exc:
        return fail(PROG, str(exc))
    try:
        grid = _grid(args.grid)
    except ValueError as exc:
        return fail(PROG, str(exc))
    try:
        check_output_folder(args.out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    try:
        profile = load_profile(args.profile)
        chosen = robot_for(profile, args.params)  # --params overrides the profile's [profile] robot
        robot, params, motor, defaulted = chosen.path, chosen.params, chosen.motor, chosen.defaulted
    except TwddrError as exc:
        return fail(PROG, str(exc))
    if motor is not None:
        return fail(PROG, f"{robot} has a [motor] table, and the region of attraction is computed for torque-driven "
                          "robots only so far; give --params with a robot file without [motor]")
    say = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    if defaulted:
        say(f"{args.params}: {', '.join(defaulted)} not given, using Table 1's values")
    notes = {"robot parameters": args.params or "Table 1 (r = 0.05 m)", "profile source": profile.source}
    if not args.quiet:
        def progress(done: int, total: int) -> None:
            if done == total or done % 50 == 0:
                print(f"\r{PROG}: {done}/{total} runs", end="\n" if done == total else "", file=sys.stderr,
                      flush=True)
    result = region_of_attraction(profile.settings, params, grid=grid, profile=profile.name, notes=notes,
                                  progress=None if args.quiet else progress)
    try:
        written = write_roa(result, args.out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    largest = result.largest_alpha0_recovered_rad
    print(f"wrote {', '.join(p.name for p in written)} to {args.out}/: largest alpha_0 recovered at rest "
          + ("none" if largest is None else f"{largest:.3g} rad")
          + f"; {result.recovered_fraction:.0%} of the (alpha_0, alpha_dot_0) grid and "
          f"{result.recovered_fraction_v0:.0%} of the (alpha_0, v_0) grid recovered "
          f"({result.runs} runs, {result.wall_s:.1f} s)")
    return 0
