"""generated/: deterministic, up to date, self-describing, and guarded by its manifest."""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import twddr_gen.model as model

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _derive(out: Path, seed: str) -> str:
    env = {**os.environ, "PYTHONHASHSEED": seed}
    res = subprocess.run([sys.executable, "-m", "derive", "--out", str(out)], cwd=ROOT, env=env,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return res.stdout


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """generated/ written once, under PYTHONHASHSEED=0: (folder, what derive printed)."""
    out = tmp_path_factory.mktemp("gen0")
    return out, _derive(out, "0")


@pytest.mark.slow
def test_derive_is_deterministic_across_hash_seeds(regenerated, tmp_path):
    """A second derivation under another hash seed writes the same bytes (the fast tier's
    derivation is the first; `make check-generated` diffs a third against the committed tree)."""
    a, _ = regenerated
    _derive(tmp_path, "4242")
    assert _files(a) == _files(tmp_path)


def test_committed_tree_is_up_to_date(regenerated):
    """The committed generated/ is exactly what derive/ writes (else: run `make derive`)."""
    out, _ = regenerated
    committed = {k: v for k, v in _files(GENERATED).items()}
    assert set(committed) == set(_files(out)), "file set differs: run `make derive`"
    stale = [n for n, data in _files(out).items() if committed[n] != data]
    assert not stale, f"stale generated files {stale}: run `make derive`"


def test_derive_prints_each_stage_with_its_time(regenerated):
    _, stdout = regenerated
    for stage in ("kinematics", "energy", "lagrange", "linearize", "emit"):
        assert any(line.strip().startswith(stage) and line.rstrip().endswith(" s") for line in stdout.splitlines())


def test_every_file_has_a_banner_and_is_in_the_manifest():
    manifest = dict(reversed(line.split("  ", 1)) for line in (GENERATED / "MANIFEST.sha256").read_text().splitlines())
    names = {p.name for p in GENERATED.iterdir() if p.is_file() and p.name != "MANIFEST.sha256"}
    assert set(manifest) == names
    for name in names:
        data = (GENERATED / name).read_bytes()
        assert hashlib.sha256(data).hexdigest() == manifest[name]
        head = data.decode()[:800]
        assert "DO NOT EDIT" in head and "SymPy 1.14.0" in head and "inputs sha256" in head, name


def test_equations_md_has_the_errata_table():
    text = (GENERATED / "EQUATIONS.md").read_text()
    assert "| eq. | printed | derived | kind |" in text
    for num in ("(15)-(16)", "(22)", "(29)", "(52)", "(55)-(57)"):
        assert f"| {num} |" in text
    for tag in ("\\tag{3}", "\\tag{31}", "\\tag{44}", "\\tag{50}", "\\tag{52}", "\\tag{55-57}"):
        assert tag in text


@pytest.fixture
def tampered(tmp_path, monkeypatch):
    copy = tmp_path / "generated"
    shutil.copytree(GENERATED, copy)
    monkeypatch.setattr(model, "_root", lambda: copy)
    for fn in (model._manifest, model.generated_module, model.default_statespace, model.c_library):
        fn.cache_clear()
    yield copy
    for fn in (model._manifest, model.generated_module, model.default_statespace, model.c_library):
        fn.cache_clear()


def test_loader_accepts_an_intact_copy(tampered):
    assert model.generated_module().rhs([0.0] * 7, [0.0] * 4, model.param_vector()).shape == (7,)


def test_loader_rejects_a_tampered_module(tampered):
    path = tampered / "twddr_model.py"
    path.write_text(path.read_text().replace("s0 = ", "s0 = 1.0001 * ", 1))
    with pytest.raises(model.ModelIntegrityError, match=r"generated/twddr_model.py .*make derive"):
        model.generated_module()


def test_loader_rejects_a_tampered_statespace(tampered):
    path = tampered / "statespace_default.json"
    path.write_text(path.read_text().replace("-15.1974569182876", "-15.0", 1))
    with pytest.raises(model.ModelIntegrityError, match=r"statespace_default.json .*make derive"):
        model.default_statespace()


def test_loader_rejects_a_missing_manifest(tampered):
    (tampered / "MANIFEST.sha256").unlink()
    with pytest.raises(model.ModelIntegrityError, match="make derive"):
        model.generated_module()
