"""``python -m derive [--out DIR]``: derive the equations of motion and write generated/.

Stages, each printed with its time:

1. kinematics   eq. (3)-(16), (22)-(27): positions, velocities, constraints, S(q)
2. energy       eq. (18)-(31): T, V, the Lagrangian
3. lagrange     eq. (33), (40)-(52): multipliers, their elimination, M s' = F
4. loads        normal loads: heave and roll freed, held by holonomic constraints
5. linearize    eq. (53)-(57): A, B about upright rest
6. motor        the motor-driven model (derive/motor.py): rotor energy, back-EMF, voltage inputs
7. emit         NumPy, C99, state space JSON, EQUATIONS.md, the MuJoCo model (MJCF),
                MANIFEST.sha256

The output is deterministic: the same inputs give byte-identical files under any
PYTHONHASHSEED. Files are written to a temporary folder first and moved into place only
when every stage has succeeded, so a failure leaves the previous tree intact.
"""

import argparse
import hashlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

from .emit.common import ROOT

MANIFEST = "MANIFEST.sha256"


def _stage(name, fn):
    t0 = time.perf_counter()
    out = fn()
    print(f"  {name:<12s} {time.perf_counter() - t0:6.2f} s", flush=True)
    return out


def build(out_dir):
    """Run every stage and write the generated tree into ``out_dir`` (must exist, empty)."""
    from . import energy, kinematics, lagrange, linearize, loads, motor
    from .emit import c_module, equations_md, mujoco_model, numpy_module, spec, statespace
    from .emit.common import banner_lines

    _stage("kinematics", lambda: (kinematics.speed_basis(), kinematics.wheel_rates()))
    _stage("energy", energy.lagrangian)
    _stage("lagrange", lambda: (lagrange.accelerations(), lagrange.constraint_forces()))
    _stage("loads", loads.ground_forces)
    A, B = _stage("linearize", linearize.state_space)
    _stage("motor", lambda: (motor.accelerations(), motor.constraint_forces(), motor.ground_forces(),
                             motor.state_space()))

    def emit():
        fns = spec.functions()
        files = {}
        files["__init__.py"] = "\n".join("# " + ln for ln in banner_lines(
            "The generated model of twddr-gen (shipped inside the package as twddr_gen.generated).")) + "\n"
        files["twddr_model.py"] = numpy_module.render(fns)
        files["twddr_model.h"], files["twddr_model.c"] = c_module.render(fns, spec.prepared())
        files["statespace_default.json"] = statespace.render(A, B)
        files["EQUATIONS.md"] = equations_md.render()
        files[mujoco_model.FILE] = mujoco_model.render()
        for name, text in files.items():
            (out_dir / name).write_text(text, encoding="utf-8", newline="\n")
        lines = [f"{hashlib.sha256((out_dir / n).read_bytes()).hexdigest()}  {n}" for n in sorted(files)]
        (out_dir / MANIFEST).write_text("\n".join(lines) + "\n", encoding="utf-8", newline="\n")
        return files

    files = _stage("emit", emit)
    return sorted(files) + [MANIFEST]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "generated"), help="output folder (default: generated/)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"derive: --out {out} is a file; give a folder", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    print(f"derive: writing {out}", flush=True)
    with tempfile.TemporaryDirectory(prefix="twddr-derive-") as tmp:
        names = build(Path(tmp))
        out.mkdir(parents=True, exist_ok=True)
        for old in out.iterdir():  # a file the generator no longer writes must not linger
            if old.is_file() and old.name not in names:
                old.unlink()
        for n in names:
            shutil.copyfile(Path(tmp) / n, out / n)
    print(f"derive: {len(names)} files in {time.perf_counter() - t0:.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
