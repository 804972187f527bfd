"""``python -m twddr_gen.tune``: the default run, its files, bad input, all-or-nothing output."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from twddr_gen.config.gains import TABLE1, load_gains
from twddr_gen.tune import Section, TuneResult, write_outputs
from twddr_gen.core.cli import EXIT_BAD_INPUT
from twddr_gen.tune.__main__ import EXIT_OK, EXIT_TARGETS_NOT_MET, main
from twddr_gen.linear.design import Design, LoopDesign, Targets, analyse_gains
from twddr_gen.tune.report import render_report

LOOPS = ("pitch", "velocity", "yaw_rate")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """`python -m twddr_gen.tune --out D` on Table 1 (a whole design and its figures: the slow
    tier; the fast tier writes the same files from a made-up result, _fake_result)."""
    root = tmp_path_factory.mktemp("tune")
    out = root / "out"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["--out", str(out)])
    return {"rc": rc, "out": out, "root": root, "stdout": so.getvalue(), "stderr": se.getvalue()}


@pytest.mark.slow
def test_default_run_meets_every_target(default_run):
    assert default_run["rc"] == EXIT_OK, default_run["stderr"]
    # re-analyse the written gains independently of the design run
    gains = load_gains(default_run["out"] / "gains.toml")
    _, checks = analyse_gains(gains, targets=Targets(), label="designed")
    assert all(c.ok for c in checks), [c.text for c in checks if not c.ok]


@pytest.mark.slow
def test_default_run_files(default_run):
    out = default_run["out"]
    report = (out / "report.md").read_text()
    for loop in LOOPS:
        assert f"| {loop} | Table 1 |" in report and f"| {loop} | designed |" in report
        for kind in ("root_locus", "bode", "step"):
            png = out / f"{loop}_{kind}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
            assert f"]({png.name})" in report
    assert "GM down" in report and "Nyquist" in report
    assert not [p for p in default_run["root"].iterdir() if ".tmp-" in p.name or ".old-" in p.name]


@pytest.mark.slow
def test_default_run_progress_lines(default_run):
    lines = default_run["stdout"].splitlines()
    for loop in LOOPS:
        assert any(f"] {loop}: Table 1 gains:" in ln for ln in lines)
        assert any(f"] {loop}: designed kp=" in ln and "meets every target" in ln for ln in lines)
    assert "wrote" in lines[-1]


def _run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.parametrize("case", ["pm-text", "pm-negative", "ms-below-1", "unknown-option", "params-missing",
                                  "params-bad-key", "gains-negative", "gains-unfiltered", "out-is-file",
                                  "uncertainty-without-robust", "robust-uncertainty-missing",
                                  "robust-uncertainty-bad", "robust-samples-negative", "robust-uncertainty-none"])
def test_bad_input_exits_2_with_one_line(case, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--out", str(out)]
    if case == "pm-text":
        argv += ["--pm", "abc"]
    elif case == "pm-negative":
        argv += ["--pm", "-5"]
    elif case == "ms-below-1":
        argv += ["--ms", "0.5"]
    elif case == "unknown-option":
        argv += ["--bogus"]
    elif case == "params-missing":
        argv += ["--params", str(tmp_path / "nope.toml")]
    elif case == "params-bad-key":
        (tmp_path / "p.toml").write_text("mass = 3.0\n")
        argv += ["--params", str(tmp_path / "p.toml")]
    elif case == "gains-negative":
        (tmp_path / "g.toml").write_text((Path(__file__).parents[1] / "src/twddr_gen/data/gains_table1.toml")
                                         .read_text().replace("kp = 250.0", "kp = -250.0"))
        argv += ["--gains", str(tmp_path / "g.toml")]
    elif case == "gains-unfiltered":
        text = (Path(__file__).parents[1] / "src/twddr_gen/data/gains_table1.toml").read_text()
        (tmp_path / "g.toml").write_text(text.replace("derivative_filter_s = 0.005", "derivative_filter_s = 0.0", 1))
        argv += ["--gains", str(tmp_path / "g.toml")]
    elif case == "out-is-file":
        out.write_text("not a directory")
    elif case == "uncertainty-without-robust":
        argv += ["--uncertainty", str(tmp_path / "u.toml")]
    elif case == "robust-uncertainty-missing":
        argv += ["--robust", "--uncertainty", str(tmp_path / "nope.toml")]
    elif case == "robust-uncertainty-bad":
        (tmp_path / "u.toml").write_text("[uncertainty]\nmass = { relative = 0.2 }\n")
        argv += ["--robust", "--uncertainty", str(tmp_path / "u.toml")]
    elif case == "robust-samples-negative":
        argv += ["--robust", "--robust-samples", "-1"]
    elif case == "robust-uncertainty-none":
        (tmp_path / "u.toml").write_text("[uncertainty]\n")
        argv += ["--robust", "--uncertainty", str(tmp_path / "u.toml")]
    rc, so, se = _run(argv, capsys)
    assert rc == EXIT_BAD_INPUT
    assert len(se.strip().splitlines()) == 1 and "error" in se and "Traceback" not in se
    assert so == ""
    assert case == "out-is-file" or not out.exists()


def test_bad_input_subprocess_no_traceback(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-m", "twddr_gen.tune", "--params", str(tmp_path / "nope.toml"),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def _fake_result() -> TuneResult:
    """Table 1's analysis standing in for a design (no search; cheap)."""
    from twddr_gen.params import DEFAULT

    targets = Targets()
    analyses, checks = analyse_gains(TABLE1, targets=targets)
    by_loop = {}
    for a in analyses:
        mine = tuple(c for c in checks if c.loop == a.loop.name)
        by_loop[a.loop.name] = LoopDesign(a.loop.name, a.gains, a, mine, 0, 0.0)
    design = Design(TABLE1, by_loop["pitch"], by_loop["velocity"], by_loop["yaw_rate"])
    return TuneResult(DEFAULT, "Table 1 (defaults)", (), targets, "Table 1", TABLE1, analyses, checks, design)


def test_report_accepts_extra_sections():
    text = render_report(_fake_result(), {}, extra_sections=[Section("Experiment 7.1 (nonlinear)", "body *md*")])
    assert "## Experiment 7.1 (nonlinear)\n\nbody *md*" in text
    assert text.index("Experiment 7.1") < text.index("## Conventions and method")


def test_failed_write_leaves_old_output_intact(tmp_path, monkeypatch):
    import twddr_gen.tune as tune

    out = tmp_path / "out"
    out.mkdir()
    (out / "marker").write_text("old")

    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(tune, "loop_figures", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_outputs(_fake_result(), out)
    assert (out / "marker").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _targets_not_met(tmp_path, monkeypatch, capsys, drawn):
    """The CLI on a fake design whose targets are not met; the figures of the loops in ``drawn``
    are drawn (each loop's three figures take seconds: the fast tier draws one loop, the slow
    tier all three)."""
    import twddr_gen.tune as tune
    import twddr_gen.tune.__main__ as cli

    draw = tune.loop_figures
    monkeypatch.setattr(cli, "run_tune", lambda *a, **k: _fake_result())
    monkeypatch.setattr(tune, "loop_figures", lambda analyses, folder, loop:
                        draw(analyses, folder, loop) if loop in drawn else {})
    rc, so, se = _run(["--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert rc == EXIT_TARGETS_NOT_MET
    assert "target not met: velocity: stable" in se and "pitch settling" in se
    assert (tmp_path / "out" / "report.md").exists() and (tmp_path / "out" / "gains.toml").exists()
    # the fast tier's check of the files the slow test_default_run_files checks on a real design
    report = (tmp_path / "out" / "report.md").read_text()
    for loop in LOOPS:
        assert f"| {loop} | Table 1 |" in report
        for kind in ("root_locus", "bode", "step"):
            png = tmp_path / "out" / f"{loop}_{kind}.png"
            if loop not in drawn:
                assert not png.exists()
                continue
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
            assert f"]({png.name})" in report
    assert "GM down" in report and "Nyquist" in report


def test_targets_not_met_exits_3_and_names_them(tmp_path, monkeypatch, capsys):
    _targets_not_met(tmp_path, monkeypatch, capsys, drawn=("pitch",))


@pytest.mark.slow
def test_targets_not_met_draws_every_loops_figures(tmp_path, monkeypatch, capsys):
    _targets_not_met(tmp_path, monkeypatch, capsys, drawn=LOOPS)


def test_write_replaces_the_old_output_as_a_whole(tmp_path, monkeypatch):
    """A successful write replaces the folder: an old file is gone, no temporaries remain."""
    import twddr_gen.tune as tune

    out = tmp_path / "out"
    out.mkdir()
    (out / "marker").write_text("old")
    monkeypatch.setattr(tune, "loop_figures", lambda analyses, folder, loop: {})
    write_outputs(_fake_result(), out)
    assert sorted(p.name for p in out.iterdir()) == ["gains.toml", "report.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_robust_models_are_the_friction_ends_then_disjoint_seeded_draws():
    """Design models: both ends of c, then the draws; check draws never repeat a design
    draw; the same seed gives the same robots (exact)."""
    from twddr_gen.config.uncertainty import DEFAULT_UNCERTAINTY
    from twddr_gen.params import DEFAULT
    from twddr_gen.tune.__main__ import robust_models

    design, pool, check = robust_models(DEFAULT_UNCERTAINTY, DEFAULT, 3, 4, 5, 7)
    assert [label for label, _ in design[:2]] == ["c = 0.3", "c = 1.5"]
    assert design[0][1] == DEFAULT.replace(c=0.3) and design[1][1] == DEFAULT.replace(c=1.5)
    assert len(design) == 5 and len(pool) == 4 and len(check) == 5
    robots = [p for _, p in design[2:] + pool + check]
    assert len({p.as_dict()["m"] for p in robots}) == 12  # all different draws
    again = robust_models(DEFAULT_UNCERTAINTY, DEFAULT, 3, 4, 5, 7)
    assert again == (design, pool, check)


def test_worst_case_picks_the_failing_model_and_counts_failures():
    from twddr_gen.linear.checks import TargetCheck
    from twddr_gen.linear.design import ModelCheck, ModelSetCheck
    from twddr_gen.params import DEFAULT

    def model(label, pm_ok, pm_violation, ms_violation):
        return ModelCheck(label, DEFAULT, (TargetCheck("pitch", "phase margin", pm_ok, f"PM {label}", pm_violation),
                                           TargetCheck("pitch", "peak sensitivity", True, f"Ms {label}", ms_violation)))

    s = ModelSetCheck((model("a", True, 0.0, 0.0), model("b", False, 0.2, 0.0), model("c", False, 0.5, 0.0)))
    worst = {c.name: (c.text, label, n) for c, label, n in s.worst()}
    assert worst["phase margin"] == ("PM c", "c", 2)
    assert worst["peak sensitivity"] == ("Ms a", "a", 0)
    assert not s.met and ModelSetCheck(s.models[:1]).met
