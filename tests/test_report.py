"""``python -m twddr_gen.report``: DIR is written all at once (paper/, recommended/, metrics.md).

The runs are replaced by a stub (the real ones take seconds and are covered by
test_sim_cli.py): what is tested is the folder handling and the summary's text.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twddr_gen import report
from twddr_gen.closedloop.scenarios import SCENARIO_IDS


def _entry(fell: bool) -> dict:
    return {"fell": fell, "message": "upright for the whole 1 s", "verdict": "no: fell" if fell else "yes: ok",
            "paper_figure": "Fig. 10", "paper_claim": "claim",
            "metrics": {"max_abs_alpha_rad": 0.1, "wheel_slipped": False, "wheel_lifted": False,
                        "target_held": True}}


def _stub(calls: list[str], fail_on: str | None = None):
    def run_experiments(run_ids, out_dir, settings, params, **kw):
        name = kw["profile_name"]
        calls.append(name)
        if name == fail_on:
            raise RuntimeError("disk on fire")
        out = Path(out_dir)
        out.mkdir(parents=True)
        entries = {r: _entry(fell=(name == "paper" and r != "7.1")) for r in run_ids}
        (out / "metrics.json").write_text(json.dumps(entries))
        return entries
    return run_experiments


def _old_out(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    for d in ("paper", "recommended", "tune"):
        (out / d).mkdir(parents=True)
        (out / d / "old.txt").write_text(d)
    (out / "metrics.md").write_text("old summary")
    return out


def test_success_replaces_the_report_and_keeps_the_other_folders(tmp_path, monkeypatch, capsys):
    out = _old_out(tmp_path)
    calls: list[str] = []
    monkeypatch.setattr(report, "run_experiments", _stub(calls))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    assert calls == ["paper", "recommended", "realistic", "recommended (LQR)"]
    assert sorted(p.name for p in out.iterdir()) == ["metrics.md", "paper", "realistic", "recommended",
                                                     "recommended-lqr", "tune"]
    text = (out / "metrics.md").read_text()
    assert "## The `recommended` profile: PID cascade and LQR side by side" in text
    assert sorted(p.name for p in (out / "paper").iterdir()) == ["metrics.json"]  # the old run is gone
    assert (out / "tune" / "old.txt").read_text() == "tune"  # another command's output is kept
    assert (out / "metrics.md").read_text().startswith("# Section 7")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_failure_in_the_second_profile_leaves_the_old_folder(tmp_path, monkeypatch):
    out = _old_out(tmp_path)
    monkeypatch.setattr(report, "run_experiments", _stub([], fail_on="recommended"))
    with pytest.raises(RuntimeError, match="disk on fire"):
        report.main(["--out", str(out), "--quiet"])
    assert (out / "metrics.md").read_text() == "old summary"
    assert all((out / d / "old.txt").read_text() == d for d in ("paper", "recommended", "tune"))
    assert sorted(p.name for p in (out / "paper").iterdir()) == ["old.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_reuse_keeps_the_reused_profile_folder(tmp_path, monkeypatch):
    out = tmp_path / "out"
    (out / "paper").mkdir(parents=True)
    (out / "paper" / "metrics.json").write_text(json.dumps({r: _entry(r != "7.1") for r in SCENARIO_IDS}))
    (out / "paper" / "7.1.png").write_bytes(b"png")
    calls: list[str] = []
    monkeypatch.setattr(report, "run_experiments", _stub(calls))
    assert report.main(["--out", str(out), "--quiet", "--reuse"]) == 0
    assert calls == ["recommended", "realistic", "recommended (LQR)"]
    assert (out / "paper" / "7.1.png").read_bytes() == b"png"


def test_bad_out_is_one_line_and_nothing_written(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert report.main(["--out", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "not a directory" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_the_summary_ends_in_full_sentences(tmp_path, monkeypatch):
    """Every summary bullet of metrics.md ends with a full stop (one used to end mid-sentence)."""
    out = tmp_path / "out"
    monkeypatch.setattr(report, "run_experiments", _stub([]))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    text = (out / "metrics.md").read_text()
    summary = text.split("## Summary")[1].split("## Per run")[0]
    bullets = [b.strip() for b in summary.split("\n- ") if b.strip()]
    assert len(bullets) >= 4
    assert all(b.endswith(".") for b in bullets), [b[-60:] for b in bullets if not b.endswith(".")]


def test_study_rates_appear_beside_the_single_runs(tmp_path, monkeypatch):
    """With a study's summary.json under out/robust/<profile>/ (make demo writes one), metrics.md
    gives its rates with their intervals; without one it says how to get them."""
    out = tmp_path / "out"
    monkeypatch.setattr(report, "run_experiments", _stub([]))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    assert "python -m twddr_gen.robust --out out/robust/<profile>" in (out / "metrics.md").read_text()
    study = out / "robust" / "recommended"
    study.mkdir(parents=True)
    (study / "summary.json").write_text(json.dumps({
        "7.1": {"runs": 20, "upright_rate": 0.85, "upright_ci95": [0.64, 0.95], "valid_rate": 0.8,
                "valid_ci95": [0.58, 0.92], "percentiles": {}},
        "study": {"runs_per_scenario": 20, "seed": 0, "uncertainty": "the defaults"}}))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    text = (out / "metrics.md").read_text()
    assert "| 7.1 | upright 85 % [64, 95]; valid 80 % [58, 92] of 20 |" in text
    assert (study / "summary.json").is_file(), "the study folder is kept"


def test_contact_columns_show_where_the_verdict_changes(tmp_path, monkeypatch):
    """out/mujoco/<profile>/metrics.json (make demo's runs with contacts) fill the columns
    "with contacts (MuJoCo)"; a run whose verdict differs is marked and named in the summary."""
    out = tmp_path / "out"
    monkeypatch.setattr(report, "run_experiments", _stub([]))
    contact = {r: {**_entry(fell=(r == "7.5")), "verdict": "no: fell at t = 0.84 s" if r == "7.5" else "yes: ok",
                   "message": "fell at t = 0.84 s (|alpha| > pi/2)" if r == "7.5" else "upright for the whole 1 s"}
               for r in ("7.1", "7.5")}
    for r in contact:
        contact[r]["metrics"] = {**contact[r]["metrics"], "max_slip_speed_m_s": 2.5 if r == "7.5" else 0.002,
                                 "max_abs_roll_rad": 1.2 if r == "7.5" else 0.0, "wheel_slipped": r == "7.5"}
    (out / "mujoco" / "recommended").mkdir(parents=True)
    (out / "mujoco" / "recommended" / "metrics.json").write_text(json.dumps(contact))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    text = (out / "metrics.md").read_text()
    assert "`recommended` with contacts (MuJoCo)" in text and "`paper` with contacts (MuJoCo)" in text
    row = next(ln for ln in text.splitlines() if ln.startswith("| 7.5 |"))
    assert "**changes**: no: fell at t = 0.84 s; max slip 2.5 m/s (skids); max roll 1.2 rad" in row
    assert "not run with contacts" in next(ln for ln in text.splitlines() if ln.startswith("| 7.2 |"))
    summary = next(ln for ln in text.splitlines() if ln.startswith("- **With contacts**"))
    assert "`recommended`: changes in 7.5 (yes -> no, fell at t = 0.84 s, max slip 2.5 m/s); the same in 7.1" in summary
    assert (out / "mujoco" / "recommended" / "metrics.json").is_file()  # kept


def test_the_realistic_profile_has_its_own_contact_column(tmp_path, monkeypatch):
    """out/mujoco/realistic/metrics.json fills the last column ("`realistic` with contacts"),
    not the recommended profile's; its changed verdict is named in the summary."""
    out = tmp_path / "out"
    monkeypatch.setattr(report, "run_experiments", _stub([]))
    contact = {"7.2": {**_entry(fell=True), "verdict": "no: fell at t = 0.91 s",
                       "message": "fell at t = 0.91 s (rolled over: |roll| > pi/3)"}}
    contact["7.2"]["metrics"] = {**contact["7.2"]["metrics"], "max_slip_speed_m_s": 3.2, "wheel_slipped": True}
    (out / "mujoco" / "realistic").mkdir(parents=True)
    (out / "mujoco" / "realistic" / "metrics.json").write_text(json.dumps(contact))
    assert report.main(["--out", str(out), "--quiet"]) == 0
    text = (out / "metrics.md").read_text()
    header = next(ln for ln in text.splitlines() if ln.startswith("| run |"))
    assert header.rstrip(" |").endswith("`realistic` with contacts (MuJoCo)")
    row = next(ln for ln in text.splitlines() if ln.startswith("| 7.2 |")).split(" | ")
    assert len(row) == len(header.split(" | "))
    assert row[-1].startswith("**changes**: no: fell at t = 0.91 s; max slip 3.2 m/s (skids)")
    assert row[8] == "not run with contacts"  # the recommended profile's contact column
    summary = next(ln for ln in text.splitlines() if ln.startswith("- **With contacts**"))
    assert "`realistic`: changes in 7.2 (yes -> no, fell at t = 0.91 s" in summary
