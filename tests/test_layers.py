"""The runtime's layers run one way (README, "Layers"): a test that reads every import.

Each module of ``src/twddr_gen`` belongs to one layer; a module may import project modules
of lower layers and of its own package, never of a higher layer or of a peer layer, and
the project's import graph has no cycle. Every ``import`` statement counts, at module level
or inside a function (a function-level import of a project module is itself an error: it
hides a dependency). Third-party libraries are confined too: python-control only in
``model`` and ``linear``, matplotlib only in the commands, ctypes only in ``model``, ``closedloop``
and the commands, MuJoCo only in ``closedloop`` (the optional plant with contacts, imported on first
use); the controllers import nothing but the standard library, NumPy and the
declaration vocabulary ``twddr_gen.core.schema``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "twddr_gen"

#: Layers from the bottom up: (name, module prefixes). A module's layer is that of its
#: longest matching prefix.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundation", ("twddr_gen", "twddr_gen.core")),
    ("model", ("twddr_gen.generated", "twddr_gen.params", "twddr_gen.model")),
    ("controllers", ("twddr_gen.controllers",)),
    ("config", ("twddr_gen.config",)),
    ("closedloop", ("twddr_gen.closedloop",)),
    ("linear", ("twddr_gen.linear",)),
    ("commands", ("twddr_gen.simulate", "twddr_gen.tune", "twddr_gen.robust", "twddr_gen.firmware",
                  "twddr_gen.report")),
    # the top-level API (twddr_gen.run / study / design): the commands' jobs as functions; the
    # package's __init__ exports its names lazily (importlib, tests/test_api.py)
    ("api", ("twddr_gen.api",)),
)
RANK = {name: i for i, (name, _) in enumerate(LAYERS)}
#: Layers of equal standing: neither may import the other.
PEERS = {frozenset(("closedloop", "linear"))}

#: Third-party top-level packages each layer may import (the standard library is free,
#: except where FORBIDDEN_STDLIB says otherwise).
THIRD_PARTY = {
    "foundation": {"numpy"},
    "model": {"numpy", "control"},
    "controllers": {"numpy"},
    "config": {"numpy"},
    "closedloop": {"numpy", "scipy", "mujoco"},
    "linear": {"numpy", "scipy", "control"},
    "commands": {"numpy", "scipy", "control", "matplotlib", "distributed", "dask"},
    "api": set(),
}
FORBIDDEN_STDLIB = {
    "foundation": {"ctypes"},
    "controllers": {"ctypes", "tomllib"},
    "config": {"ctypes"},
    "linear": {"ctypes"},
}
#: The controllers are what firmware runs: of the project, only the declaration vocabulary.
CONTROLLER_PROJECT_IMPORTS = {"twddr_gen.core.schema"}


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str:
    best, best_len = None, -1
    for name, prefixes in LAYERS:
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = name, len(p)
    assert best is not None, f"{module} is in no layer: add it to LAYERS in tests/test_layers.py"
    return best


def _modules() -> dict[str, Path]:
    mods = {}
    for path in sorted(SRC.rglob("*.py")):
        if "generated" in path.relative_to(SRC).parts[:1]:
            continue
        mods[module_name(path)] = path
    return mods


MODULES = _modules()


def _is_package(module: str) -> bool:
    return MODULES[module].name == "__init__.py"


def imports_of(module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for every import statement of ``module``."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    top_level = {id(n) for n in tree.body}
    # statements nested in if/try at module level still run at import time
    for node in tree.body:
        if isinstance(node, (ast.If, ast.Try)):
            top_level |= {id(n) for n in ast.walk(node)}
    out = []
    package = module if _is_package(module) else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, id(node) in top_level) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if node.module is None or node.level:
                # `from . import x` / `from .pkg import x`: x may be a submodule
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    out.append((sub if sub in MODULES else target, node.lineno, id(node) in top_level))
            else:
                out.append((target, node.lineno, id(node) in top_level))
    return out


def _project_target(name: str) -> str | None:
    if name != "twddr_gen" and not name.startswith("twddr_gen."):
        return None
    while name not in MODULES and "." in name:
        name = name.rpartition(".")[0]
    return name if name in MODULES else None


def _violations() -> list[str]:
    bad = []
    for mod in MODULES:
        layer = layer_of(mod)
        for name, line, top in imports_of(mod):
            where = f"{MODULES[mod].relative_to(SRC.parent)}:{line}"
            target = _project_target(name)
            if target is None:
                root = name.split(".")[0]
                if root in sys.stdlib_module_names or root == "__future__":
                    if root in FORBIDDEN_STDLIB.get(layer, set()):
                        bad.append(f"{where}: layer {layer} imports {root}")
                elif root not in THIRD_PARTY[layer]:
                    bad.append(f"{where}: layer {layer} imports {root} (allowed: "
                               f"{', '.join(sorted(THIRD_PARTY[layer]))})")
                continue
            if target == mod or (target == "twddr_gen" and name == "twddr_gen"):
                continue
            if not top:
                bad.append(f"{where}: function-level import of {target} (import it at the top)")
            if target.endswith(".__main__"):
                bad.append(f"{where}: imports the command module {target}")
            tl = layer_of(target)
            if layer == "controllers" and tl != "controllers" and target not in CONTROLLER_PROJECT_IMPORTS:
                bad.append(f"{where}: the controllers import {target} (only numpy, math and twddr_gen.core.schema)")
            elif frozenset((layer, tl)) in PEERS:
                bad.append(f"{where}: {layer} imports its peer layer {tl} ({target})")
            elif RANK[tl] > RANK[layer]:
                bad.append(f"{where}: {layer} imports the higher layer {tl} ({target})")
    return bad


def _graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = {m: set() for m in MODULES}
    for mod in MODULES:
        for name, _, _ in imports_of(mod):
            t = _project_target(name)
            if t is not None and t != mod and not (t == "twddr_gen" and mod != "twddr_gen"):
                g[mod].add(t)
    return g


def test_every_module_has_a_layer():
    for mod in MODULES:
        layer_of(mod)


def test_imports_run_one_way():
    bad = _violations()
    assert not bad, "imports against the layer rule:\n" + "\n".join(bad)


def test_no_import_cycle():
    g = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(g[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state:
            cycle = visit(m)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_rule_can_fail(tmp_path, monkeypatch):
    """The checker catches an upward import, a function-level import and a cycle."""
    fake = tmp_path / "twddr_gen"
    (fake / "controllers").mkdir(parents=True)
    (fake / "closedloop").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "controllers" / "__init__.py").write_text("")
    (fake / "closedloop" / "__init__.py").write_text("")
    (fake / "controllers" / "pid.py").write_text("import matplotlib\nfrom ..closedloop import engine\n")
    (fake / "closedloop" / "engine.py").write_text("def f():\n    from ..controllers import pid\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", fake)
    monkeypatch.setattr(sys.modules[__name__], "MODULES", _modules())
    text = "\n".join(_violations())
    assert "layer controllers imports matplotlib" in text
    assert "the controllers import twddr_gen.closedloop.engine" in text
    assert "function-level import of twddr_gen.controllers.pid" in text
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_import_cycle()


# (NumPy itself loads ctypes, so the static rule above is what keeps ctypes out.)
@pytest.mark.parametrize("module, absent", [
    ("twddr_gen.config.profiles", ("matplotlib", "control", "scipy")),
    ("twddr_gen.controllers.cascade", ("matplotlib", "control", "scipy", "tomllib")),
    ("twddr_gen.closedloop.scenarios", ("matplotlib", "control", "mujoco")),
])
def test_importing_a_low_layer_loads_no_heavy_library(module, absent):
    code = (f"import sys, {module}; bad = [m for m in {absent!r} if m in sys.modules]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, f"importing {module} loads {res.stdout.strip() or res.stderr}"


#: What the top of ``src/twddr_gen`` may hold besides the layers' and commands' folders: the
#: package's ``__init__``, the contract's ``model`` and ``params``, and data (not code).
TOP_LEVEL_FILES = {"__init__.py", "model.py", "params.py", "py.typed"}
DATA_FOLDERS = {"data", "csrc"}


def test_the_tree_shows_the_layers():
    """One folder per layer and per command; at the top only the contract's modules."""
    folders = {prefix.split(".")[1] for _, prefixes in LAYERS for prefix in prefixes if prefix.count(".") == 1}
    folders -= {"params", "model", "generated"}
    for entry in sorted(SRC.iterdir()):
        if entry.name in ("__pycache__",) or entry.name.endswith(".so") or entry.name.endswith(".egg-info"):
            continue
        if entry.is_dir():
            assert entry.name in folders | DATA_FOLDERS, (
                f"src/twddr_gen/{entry.name}/ is neither a layer, a command nor data: add it to LAYERS")
            if entry.name in folders:
                assert (entry / "__init__.py").is_file(), f"src/twddr_gen/{entry.name}/ has no __init__.py"
        else:
            assert entry.name in TOP_LEVEL_FILES, (
                f"src/twddr_gen/{entry.name} lies loose at the top: move it into its layer's folder")
    for name in folders:
        assert (SRC / name).is_dir(), f"LAYERS names twddr_gen.{name}, which is not a folder"


def test_commands_are_entry_points():
    """Each command folder runs as ``python -m twddr_gen.NAME`` (it has a ``__main__``)."""
    for prefix in dict(LAYERS)["commands"]:
        name = prefix.split(".")[1]
        assert (SRC / name / "__main__.py").is_file(), f"python -m {prefix} would not run: no __main__.py"


def test_the_package_never_imports_the_developer_tools():
    """``tools/`` (benchmarks, the tables' writer) and ``derive/`` stay outside the wheel."""
    bad = [f"{MODULES[m].relative_to(SRC.parent)}:{line}: imports {name}"
           for m in MODULES for name, line, _ in imports_of(m) if name.split(".")[0] in ("tools", "derive")]
    assert not bad, "\n".join(bad)
