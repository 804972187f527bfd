"""Bad input never reaches a traceback (issue 27): a corpus of bad inputs for every command.

Each case is a family member of one cause (a file that is not UTF-8, a number beyond a float,
an output folder that cannot be written, a run-time check, unbounded work, a name that would
reach C or a path, a malformed ``--scheduler``, an interrupt, ...), given to one command in
the way a user gives it: a robot file (``--params`` or a profile's ``[profile] robot``), a
profile, a gain file, an uncertainty file, an option, an output folder. Every case asserts
exit 2 (130 for Ctrl-C), exactly one line on stderr that names the thing, no traceback, and
nothing written: the output folder is not created and no temporary folder is left beside it.

The commands' ``main(argv)`` run in-process (each case fails before any work, in
milliseconds); a handful run through ``python -m twddr_gen.NAME`` to prove the real entry
points, and the scheduler's deadline runs at full length in the slow tier.
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import pytest

import twddr_gen.firmware as firmware
import twddr_gen.report as report
import twddr_gen.robust.cli as robust_cli
import twddr_gen.robust.execute as execute
import twddr_gen.robust.roa_output as roa_output
import twddr_gen.simulate.__main__ as simulate_cli
import twddr_gen.simulate.limits_map as limits_cli
import twddr_gen.tune.__main__ as tune_cli
from twddr_gen.config import docs as config_docs
from twddr_gen import params as params_mod

ROOT = Path(__file__).resolve().parents[1]

# ------------------------------------------------------------------ the commands
#: name -> (main, the arguments before the case's own, does it take --quiet)
COMMANDS: dict[str, tuple[Callable[..., int], list[str]]] = {
    "simulate": (simulate_cli.main, ["7.1", "--quiet"]),
    "tune": (tune_cli.main, ["--quiet"]),
    "robust": (robust_cli.main, ["7.1", "--runs", "2", "--quiet"]),
    "roa": (robust_cli.main, ["roa", "--quiet"]),
    "limits_map": (limits_cli.main, ["--quiet", "--limits", "2", "--profile", "paper"]),  # gains: no design
    "firmware": (firmware.main, []),
    "report": (report.main, ["--quiet"]),
}
#: Commands that take ``--params FILE`` / ``--profile FILE`` / ``--gains FILE``.
PARAMS_COMMANDS = ("simulate", "tune", "robust", "roa", "limits_map", "report")
PROFILE_COMMANDS = ("simulate", "tune", "robust", "roa", "limits_map", "firmware")
GAINS_COMMANDS = ("simulate", "tune", "limits_map")


def _run(capsys, tmp_path: Path, command: str, argv: list[str], out: Path | None = None) -> tuple[int, list[str]]:
    """Run ``command`` with ``argv`` and ``--out``; return the exit code and stderr's lines, checking
    that nothing was written."""
    main, pre = COMMANDS[command]
    out = tmp_path / "out" if out is None else out
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main([*pre, *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert not out.exists(), f"{command} wrote {out}"
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "a file or temporary folder was left"
    return code, lines


def _bad(capsys, tmp_path: Path, command: str, argv: list[str], *needles: str, out: Path | None = None) -> str:
    code, lines = _run(capsys, tmp_path, command, argv, out)
    assert code == 2, (code, lines)
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ robot files
MOTOR = "[motor]\nK_t = 0.02012\nK_b = 0.020121\nR_a = 1.2\nn_g = 16.0\nJ_m = 3.4e-6\nV_max = 24.0\n"
BIG = "1" + "0" * 400

#: Robot files a user might give, one per cause (bytes, a needle of the message).
BAD_ROBOTS: dict[str, tuple[bytes, str]] = {
    "binary": (bytes(range(256)), "not UTF-8 text"),
    "utf16": ("m = 2.0\n".encode("utf-16"), "not UTF-8 text"),
    "latin1": ("# masse de l'\xe9l\xe8ve\nm = 2.0\n".encode("latin-1"), "not UTF-8 text"),
    "empty_bytes_nul": (b"m = 2.0\x00\n", "not valid TOML"),
    "not_toml": (b"m = = 2\n", "not valid TOML"),
    "huge_int": (f"m = {BIG}\n".encode(), "outside a float's range"),
    "huge_int_motor": (MOTOR.replace("K_t = 0.02012", f"K_t = {BIG}").encode(), "motor.K_t"),
    "huge_int_J_m": (MOTOR.replace("J_m = 3.4e-6", f"J_m = {BIG}").encode(), "motor.J_m"),
    "inf": (b"m = inf\n", "not finite"),
    "nan": (b"L = nan\n", "not finite"),
    "float_too_big": (b"d = 1e400\n", "not finite"),
    "negative": (b"m = -1.0\n", "m = -1"),
    "string": (b'm = "heavy"\n', "not a number"),
    "bool": (b"m = true\n", "m = True"),
    "unknown_key": (b"mass = 2.0\n", "mass"),
    "unknown_table": (b"[body]\nm = 2.0\n", "[body]"),
    "motor_incomplete": (b"[motor]\nK_t = 0.02\n", "motor.K_b is missing"),
    "motor_singular": (MOTOR.replace("K_t = 0.02012", "K_t = 1e300").encode(), "singular"),
    "motor_not_table": (b"motor = 3\n", "motor = 3"),
    "triangle": (b"I_z = 10.0\n", "triangle inequality"),
}


@pytest.mark.parametrize("command", PARAMS_COMMANDS)
@pytest.mark.parametrize("case", sorted(BAD_ROBOTS))
def test_bad_robot_file_via_params(case, command, tmp_path, capsys):
    data, needle = BAD_ROBOTS[case]
    robot = tmp_path / "robot.toml"
    robot.write_bytes(data)
    _bad(capsys, tmp_path, command, ["--params", str(robot)], str(robot), needle)


@pytest.mark.parametrize("case", sorted(BAD_ROBOTS))
def test_bad_robot_file_via_params_command(case, tmp_path, capsys):
    data, needle = BAD_ROBOTS[case]
    robot = tmp_path / "robot.toml"
    robot.write_bytes(data)
    code = params_mod.main([str(robot)])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert str(robot) in lines[0] and needle in lines[0], lines[0]
    assert captured.out == ""


@pytest.mark.parametrize("command", ["simulate", "firmware", "robust", "tune"])
@pytest.mark.parametrize("case", ["binary", "huge_int", "motor_singular", "triangle"])
def test_bad_robot_named_by_a_profile(case, command, tmp_path, capsys):
    """A profile's ``[profile] robot`` naming a bad file: the same one line (firmware included)."""
    data, needle = BAD_ROBOTS[case]
    robot = tmp_path / "robot.toml"
    robot.write_bytes(data)
    profile = tmp_path / "p.toml"
    profile.write_text(f'[profile]\nname = "p"\nrobot = "{robot}"\n')
    _bad(capsys, tmp_path, command, ["--profile", str(profile)], needle)


# ------------------------------------------------------------------ profiles
#: Profiles, one per cause (text or bytes, a needle of the message).
BAD_PROFILES: dict[str, tuple[str | bytes, str]] = {
    "binary": (b"\xff\xfe\x00[profile]", "not UTF-8 text"),
    "utf16": ('[profile]\nname = "x"\n'.encode("utf-16"), "not UTF-8 text"),
    "not_toml": ("[simulation\n", "not valid TOML"),
    "seed_huge": (f"[simulation]\nseed = {BIG}\n", "simulation.seed"),
    "seed_float": ("[simulation]\nseed = 0.0\n", "seed = 0.0 must be an integer"),
    "seed_negative": ("[simulation]\nseed = -1\n", "simulation.seed = -1"),
    "delay_huge": ("[simulation]\ndelay_samples = 1000000\n", "[0, 1000]"),
    "delay_big_int": (f"[simulation]\ndelay_samples = {BIG}\n", "[0, 1000]"),
    "sample_time_tiny": ("[simulation]\nsample_time_s = 1e-9\n", "steps"),
    "max_step_tiny": ("[simulation]\nmax_step_s = 1e-12\n", "steps"),
    "sample_time_long": ("[simulation]\nsample_time_s = 100.0\n", "not shorter than run_lengths"),
    "sample_time_huge_int": (f"[simulation]\nsample_time_s = {BIG}\n", "outside a float's range"),
    "run_length_huge": ("[run_lengths]\nforce_s = 1e9\n", "steps"),
    "imu_rate": ("[sensors.imu]\nrate_hz = 10\n", "sensors.imu.rate_hz"),
    "imu_rate_estimator": ('[estimator]\nkind = "complementary"\n[sensors.imu]\nrate_hz = 999.0\n',
                           "sensors.imu.rate_hz"),
    "kalman_no_noise": ('[estimator]\nkind = "kalman"\n[sensors.imu]\ngyro_noise_density = 0.0\ngyro_lsb = 0.0\n',
                        "gyro_noise_density"),
    "kalman_no_accel_noise": ('[estimator]\nkind = "kalman"\n[sensors.imu]\naccel_noise_density = 0.0\n'
                              'accel_lsb = 0.0\n', "accel_noise_density"),
    "process_force_huge": ('[estimator]\nkind = "kalman"\nprocess_force_N = 1e300\n', "process_force_N"),
    "process_torque_huge": ("[estimator]\nprocess_torque_Nm = 1e300\n", "process_torque_Nm"),
    "gain_huge_int": (f"[gains.pitch]\nkp = {BIG}\nki = 0\nkd = 0\nderivative_filter_s = 0.005\n"
                      "[gains.velocity]\nkp = 0\nki = 0\nkd = 0\nderivative_filter_s = 0.005\n"
                      "[gains.yaw_rate]\nkp = 0\nki = 0\nkd = 0\nderivative_filter_s = 0.005\n", "gains.pitch.kp"),
    "name_c_comment": ('[profile]\nname = "x */ int injected = 1; /*"\n', "profile.name"),
    "name_escape": ('[profile]\nname = "../../escape"\n', "profile.name"),
    "name_slash": ('[profile]\nname = "a/b"\n', "profile.name"),
    "name_newline": ('[profile]\nname = "a\\nb"\n', "profile.name"),
    "name_not_string": ("[profile]\nname = 3\n", "profile.name"),
    "unknown_table": ("[simulations]\nseed = 1\n", "[simulations]"),
    "robot_missing": ('[profile]\nrobot = "no_such_robot"\n', "profile.robot"),
    "tune_samples_huge": ("[tune]\nrobust_samples = 1000000000\n", "tune.robust_samples"),
    "uncertainty_width": ("[uncertainty]\nm = { low = -1.7e308, high = 1.7e308 }\n", "float"),
}


@pytest.mark.parametrize("command", PROFILE_COMMANDS)
@pytest.mark.parametrize("case", sorted(BAD_PROFILES))
def test_bad_profile(case, command, tmp_path, capsys):
    text, needle = BAD_PROFILES[case]
    profile = tmp_path / "prof.toml"
    if isinstance(text, bytes):
        profile.write_bytes(text)
    else:
        profile.write_text(text, encoding="utf-8")
    _bad(capsys, tmp_path, command, ["--profile", str(profile)], needle)


def test_a_profile_name_never_reaches_c_or_a_path(tmp_path):
    """The header's comment holds the name's safe form, and a file's stem becomes a safe name."""
    from_stem = tmp_path / "my profile *x.toml"
    from_stem.write_text("")
    prof = firmware.load_profile(str(from_stem))
    assert prof.name == "my_profile__x"
    header = firmware.config_header("x */ int injected = 1; /*", prof.settings, params_mod.DEFAULT)
    first = header.splitlines()[0]
    assert first.count("/*") == 1 and "*/" not in first and "injected" in first and " = 1" not in first


# ------------------------------------------------------------------ gain files
BAD_GAINS: dict[str, tuple[bytes, str]] = {
    "binary": (b"\x80\x81\x82", "not UTF-8 text"),
    "not_toml": (b"[pitch\n", "not valid TOML"),
    "huge_int": (f"[pitch]\nkp = {BIG}\n".encode(), "pitch.kp"),
    "string": (b"[pitch]\nkp = 'high'\n", "pitch.kp"),
}


@pytest.mark.parametrize("command", GAINS_COMMANDS)
@pytest.mark.parametrize("case", sorted(BAD_GAINS))
def test_bad_gain_file(case, command, tmp_path, capsys):
    data, needle = BAD_GAINS[case]
    gains = tmp_path / "gains.toml"
    gains.write_bytes(data)
    _bad(capsys, tmp_path, command, ["--gains", str(gains)], str(gains), needle)


# ------------------------------------------------------------------ uncertainty files
BAD_UNCERTAINTY: dict[str, tuple[bytes, str]] = {
    "binary": (b"\xff\x00\xfe", "not UTF-8 text"),
    "not_toml": (b"m = {\n", "not valid TOML"),
    "width_overflow": (b"m = { low = -1.7e308, high = 1.7e308 }\n", "float"),
    "width_overflow_normal": (b'm = { low = -1.7e308, high = 1.7e308, distribution = "normal" }\n', "float"),
    "huge_int": (f"m = {{ low = 0, high = {BIG} }}\n".encode(), "outside a float's range"),
    "both_forms": (b"m = { relative = 0.1 }\n[uncertainty]\nc = { relative = 0.1 }\n", "both the table"),
    "a_profile": (b'[profile]\nname = "p"\n[uncertainty]\nm = { relative = 0.1 }\n', "is a profile"),
    "unknown_name": (b"mass = { relative = 0.1 }\n", "mass"),
}


@pytest.mark.parametrize("command", ["robust", "tune"])
@pytest.mark.parametrize("case", sorted(BAD_UNCERTAINTY))
def test_bad_uncertainty_file(case, command, tmp_path, capsys):
    data, needle = BAD_UNCERTAINTY[case]
    unc = tmp_path / "u.toml"
    unc.write_bytes(data)
    extra = ["--robust"] if command == "tune" else []
    _bad(capsys, tmp_path, command, [*extra, "--uncertainty", str(unc)], str(unc), needle)


def test_a_truncated_normal_draw_gives_up(monkeypatch):
    """A range the normal never falls in (here: forced) ends in an UncertaintyError, not a loop."""
    import numpy as np

    from twddr_gen.config.uncertainty import Distribution, UncertaintyError

    class Far:
        def normal(self, centre, sigma):
            return 1e9

    with pytest.raises(UncertaintyError, match="tries"):
        Distribution(relative=0.1, distribution="normal").draw(1.0, Far())  # type: ignore[arg-type]
    assert 0.9 <= Distribution(relative=0.1, distribution="normal").draw(1.0, np.random.default_rng(0)) <= 1.1


# ------------------------------------------------------------------ options: bounded work
BAD_OPTIONS: list[tuple[str, list[str], str]] = [
    ("simulate", ["--duration", "1e9"], "steps"),
    ("simulate", ["--duration-scale", "1e12"], "steps"),
    ("simulate", ["--sample-time", "1e-9"], "steps"),
    ("simulate", ["--sample-time", "100", "--duration", "2"], "not shorter than run_lengths"),
    ("simulate", ["--duration", "1e-6"], "not shorter"),
    ("simulate", ["--seed", "-1"], "--seed"),
    ("simulate", ["--mu", "nan"], "--mu"),
    ("simulate", ["--bogus"], "--bogus"),
    ("simulate", ["7.9"], "7.9"),
    ("robust", ["--runs", "1000000000"], "--runs 1000000000 is above 100000"),
    ("robust", ["--runs", "0"], "--runs"),
    ("robust", ["--runs", "many"], "--runs"),
    ("robust", ["--workers", "0"], "--workers"),
    ("robust", ["--scheduler", "bogus"], "--scheduler 'bogus'"),
    ("robust", ["--scheduler", "http://127.0.0.1:8787"], "--scheduler 'http://127.0.0.1:8787'"),
    ("robust", ["--scheduler", "tcp://host"], "--scheduler 'tcp://host'"),
    ("robust", ["--scheduler", "tcp://host:99999"], "--scheduler"),
    ("robust", ["7.9"], "7.9"),
    ("robust", ["--workers", "100000"], "--workers 100000"),
    ("robust", ["--seed", str(2 ** 40)], "--seed"),
    ("tune", ["--workers", "100000"], "--workers 100000 is above 256"),
    ("tune", ["--robust", "--robust-samples", "1000000000"], "--robust-samples 1000000000 is above 10000"),
    ("tune", ["--robust", "--check-samples", "1000000000"], "--check-samples"),
    ("limits_map", ["--recovery", "1e9"], "--recovery"),
    ("limits_map", ["--tol", "1e-300"], "--tol"),
    ("roa", ["--grid", "100001"], "--grid 100001 is above 201"),
    ("roa", ["--grid", "4"], "--grid 4"),
    ("roa", ["--grid", "x"], "--grid 'x'"),
    ("tune", ["--sample-time", "2"], "--sample-time"),
    ("tune", ["--profile", "realistic", "--sample-time", "0.002"], "does not fit profile realistic"),
    ("tune", ["--profile", "realistic", "--method", "lqr", "--sample-time", "0.002"], "sensors.imu.rate_hz"),
    ("simulate", ["--profile", "realistic", "--sample-time", "0.002"], "sensors.imu.rate_hz"),
    ("tune", ["--robust-samples", "-3"], "--robust-samples"),
    ("firmware", ["--duration", "1e9"], "--duration"),
    ("firmware", ["--duration", "nan"], "--duration"),
    ("limits_map", ["--tol", "2"], "--tol"),
    ("limits_map", ["--limits", "2,x"], "'x'"),
    ("report", ["--bogus"], "--bogus"),
]


@pytest.mark.parametrize("command, argv, needle", BAD_OPTIONS, ids=[f"{c}-{' '.join(a)}" for c, a, _ in BAD_OPTIONS])
def test_bad_option(command, argv, needle, tmp_path, capsys):
    _bad(capsys, tmp_path, command, argv, needle)


@pytest.mark.parametrize("argv, needle", [(["--bogus"], "--bogus"), (["out.md"], "> out.md")])
def test_config_takes_no_arguments(argv, needle, capsys):
    assert config_docs.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and captured.out == ""


def test_config_prints_the_documentation(capsys):
    assert config_docs.main([]) == 0
    assert capsys.readouterr().out == (ROOT / "docs" / "CONFIGURATION.md").read_text(encoding="utf-8")


# ------------------------------------------------------------------ output folders
def _unwritable_folders(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    return {"proc": Path("/proc/twddr-x/out"), "proc_top": Path("/proc/twddr-out"), "under_a_file": a_file / "out",
            "is_a_file": a_file}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("where", ["proc", "proc_top", "under_a_file", "is_a_file"])
def test_unwritable_output_folder(where, command, tmp_path, capsys):
    out = _unwritable_folders(tmp_path)[where]
    main, pre = COMMANDS[command]
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main([*pre, "--out", str(out)])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "--out" in lines[0] and str(out) in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_read_only_parent(command, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _bad(capsys, tmp_path, command, [], "cannot write", out=ro / "nested" / "out")
    finally:
        ro.chmod(0o755)


def test_a_full_disk_on_the_write_is_one_line(tmp_path, capsys, monkeypatch):
    """An OSError while writing (no space left) is one line, and the folder is not half-written."""
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "vectors.txt")

    monkeypatch.setattr(firmware, "_write_vectors", full)
    monkeypatch.setattr(firmware, "vectors", lambda *a, **k: [])
    monkeypatch.setattr(firmware, "lqr_vectors", lambda *a, **k: [])
    monkeypatch.setattr(firmware, "kalman_vectors", lambda *a, **k: [])
    line = _bad(capsys, tmp_path, "firmware", [], "vectors.txt", os.strerror(errno.ENOSPC))
    assert "cannot write" in line


# ------------------------------------------------------------------ run-time errors, Ctrl-C
#: Where each command spends its time: replaced by a function that raises.
WORK = {
    "simulate": (simulate_cli, "run_experiments"),
    "tune": (tune_cli, "run_tune"),
    "robust": (robust_cli, "execute"),
    "roa": (roa_output, "region_of_attraction"),
    "limits_map": (limits_cli, "limits_map"),
    "firmware": (firmware, "vectors"),
    "report": (report, "run_profiles"),
}


def _raising(exc: BaseException):
    def f(*args, **kwargs):
        raise exc
    return f


@pytest.mark.parametrize("command", sorted(WORK))
def test_ctrl_c_is_one_line_and_exit_130(command, tmp_path, capsys, monkeypatch):
    module, name = WORK[command]
    monkeypatch.setattr(module, name, _raising(KeyboardInterrupt()))
    code, lines = _run(capsys, tmp_path, command, [])
    assert code == 130 and len(lines) == 1 and "interrupted; nothing written" in lines[0], lines


@pytest.mark.parametrize("command", sorted(WORK))
@pytest.mark.parametrize("exc", [OverflowError("math range error"), ValueError("array must not contain infs"),
                                 MemoryError()], ids=["overflow", "value", "memory"])
def test_a_run_time_error_from_the_numbers_is_one_line(command, exc, tmp_path, capsys, monkeypatch):
    module, name = WORK[command]
    monkeypatch.setattr(module, name, _raising(exc))
    code, lines = _run(capsys, tmp_path, command, [])
    assert code == 2 and len(lines) == 1, lines


def test_ctrl_c_in_params_and_config(capsys, monkeypatch):
    monkeypatch.setattr(params_mod, "load_robot", _raising(KeyboardInterrupt()))
    assert params_mod.main([str(ROOT / "src" / "twddr_gen" / "data" / "robots" / "motor_example.toml")]) == 130
    monkeypatch.setattr(config_docs, "configuration_markdown", _raising(KeyboardInterrupt()))
    assert config_docs.main([]) == 130
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all("interrupted" in line for line in lines)


def test_numpy_warnings_are_quiet_under_quiet(capsys):
    """A command's --quiet silences NumPy's RuntimeWarnings too (m = 1e300 overflows its squares)."""
    import warnings

    import numpy as np

    from twddr_gen.core.cli import command

    @command("prog")
    def main(argv=None):
        np.float64(1e300) * np.float64(1e300)
        return 0

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["--quiet"]) == 0
        with pytest.raises(RuntimeWarning):
            main([])


# ------------------------------------------------------------------ the scheduler's deadline
def _silent_listener() -> tuple[socket.socket, str]:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                held.append(srv.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"


def test_a_listener_that_never_speaks_is_refused_by_the_deadline(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(execute, "CONNECT_DEADLINE_S", 1.0)
    srv, address = _silent_listener()
    try:
        t0 = time.perf_counter()
        _bad(capsys, tmp_path, "robust", ["--scheduler", address, "--uncertainty", "none"], address,
             "handshake within 1 s")
        assert time.perf_counter() - t0 < 10.0
    finally:
        srv.close()


@pytest.mark.slow
def test_the_real_entry_point_refuses_a_silent_listener_within_20_s(tmp_path):
    srv, address = _silent_listener()
    try:
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "twddr_gen.robust", "7.1", "--runs", "1", "--scheduler", address,
                              "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
        took = time.perf_counter() - t0
    finally:
        srv.close()
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert took < 20.0, took
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ the real entry points
def _python_m(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


ENTRY_CASES = [
    pytest.param("twddr_gen.params", ["robot.bin"], "not UTF-8 text", id="params"),
    pytest.param("twddr_gen.config", ["--bogus"], "--bogus", id="config"),
    pytest.param("twddr_gen.simulate", ["7.1", "--profile", "escape.toml"], "profile.name", id="simulate"),
    pytest.param("twddr_gen.robust", ["--scheduler", "bogus", "--out", "o"], "--scheduler", id="robust",
                 marks=pytest.mark.slow),
    pytest.param("twddr_gen.tune", ["--params", "robot.bin"], "not UTF-8 text", id="tune", marks=pytest.mark.slow),
    pytest.param("twddr_gen.firmware", ["--profile", "escape.toml"], "profile.name", id="firmware",
                 marks=pytest.mark.slow),
]


@pytest.mark.parametrize("module, argv, needle", ENTRY_CASES)
def test_entry_points_answer_bad_input_with_one_line(module, argv, needle, tmp_path):
    """Cases through ``python -m``, each in its own process (the light ones in the fast tier)."""
    (tmp_path / "robot.bin").write_bytes(bytes(range(256)))
    (tmp_path / "escape.toml").write_text('[profile]\nname = "../../escape"\n')
    res = _python_m(module, argv, tmp_path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, (module, res.stderr)
    assert needle in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["escape.toml", "robot.bin"]


@pytest.mark.slow
@pytest.mark.parametrize("module, argv, ready", [
    ("twddr_gen.simulate", ["all", "--profile", "recommended"], "simulated"),
    ("twddr_gen.tune", ["--profile", "recommended"], None),
    ("twddr_gen.robust", ["all", "--runs", "2000"], " runs, about"),  # the workers are up (the study runs)
    ("twddr_gen.robust", ["roa", "--grid", "101"], " runs"),
    ("twddr_gen.firmware", ["--duration", "600"], None),
])
def test_ctrl_c_through_the_entry_point(module, argv, ready, tmp_path):
    """SIGINT to the whole process group mid-work (once the command says it works, or after 8 s):
    one line, exit 130, no worker's traceback, nothing written."""
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", module, *argv, "--out", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines: list[str] = []
    seen = threading.Event()

    def read() -> None:
        assert p.stderr is not None
        for line in p.stderr:
            lines.append(line)
            if ready is not None and ready in line:
                seen.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if ready is None:
        time.sleep(8.0)
    else:
        assert seen.wait(90.0), "".join(lines)
    os.killpg(p.pid, signal.SIGINT)
    p.wait(timeout=60)
    reader.join(10)
    err = "".join(lines)
    assert p.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].endswith("interrupted; nothing written"), err
    assert not out.exists()
