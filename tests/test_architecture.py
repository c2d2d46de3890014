"""The import rules of the package, read from the source with ``ast`` (nothing is imported).

Imports flow one way: ``mav.shared`` <- the evolver, the viewer, the studies and the envs <- ``mav.cli``.
- the viewer imports only ``mav.shared`` (no evolver, studies, envs, ``mav.cli`` or package root);
- the envs import only ``mav.shared``;
- the studies never import the viewer;
- ``mav.shared`` imports none of the evolver, the viewer and the studies;
- nothing in ``mav.shared`` imports the package root ``mav`` (``mav/__init__.py`` re-exports from
  every program, so importing it from the shared model would pull them all in);
- ``mav.shared.compat``, the old file formats, imports nothing of mav.

The studies are the sweeps and the reports built from many runs: the package ``mav.studies``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "mav"


def module_name(path: Path) -> str:
    """``src/mav/shared/kernel.py`` -> ``mav.shared.kernel``; a package's ``__init__`` -> the package."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_studies(name: str) -> bool:
    """A module of the studies program (sweeps and reports)."""
    return name == "mav.studies" or name.startswith("mav.studies.")


def is_evolver(name: str) -> bool:
    """A module of the evolver program."""
    return name == "mav.evolver" or name.startswith("mav.evolver.")


def is_viewer(name: str) -> bool:
    return name == "mav.viewer" or name.startswith("mav.viewer.")


def is_shared(name: str) -> bool:
    return name == "mav.shared" or name.startswith("mav.shared.")


def is_envs(name: str) -> bool:
    return name == "mav.envs" or name.startswith("mav.envs.")


def is_mav(name: str) -> bool:
    """Any module of the package, the root ``mav`` included."""
    return name == "mav" or name.startswith("mav.")


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path``, at any depth (also inside functions).

    ``from mav.shared import kernel`` yields both ``mav.shared`` and ``mav.shared.kernel``: the name may
    be a module or an attribute, and either way the package is imported. ``from mav import x`` yields
    ``mav`` (the package root) and ``mav.x``.
    """
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{alias.name}") for alias in node.names if alias.name != "*"]
    return out


def modules() -> list[tuple[str, Path]]:
    return sorted((module_name(p), p) for p in PACKAGE.rglob("*.py"))


def violations(importer, forbidden) -> list[str]:
    """``file:line: importer imports target`` for every import by a module ``importer`` accepts of a
    module ``forbidden`` accepts."""
    bad = []
    for name, path in modules():
        if not importer(name):
            continue
        for line, target in imports(path):
            if forbidden(target):
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {name} imports {target}")
    return sorted(set(bad))


def test_the_scan_sees_every_program():
    """Guard against a scan that finds nothing: each program exists and has imports to check."""
    names = [n for n, _ in modules()]
    for test in (is_shared, is_evolver, is_viewer, is_studies, is_envs):
        assert any(test(n) for n in names), test.__name__
    assert ("mav.shared.config" in {t for _, t in imports(PACKAGE / "shared" / "network.py")})


def test_viewer_imports_only_the_shared_model():
    """The individual file is the only thing that passes from the evolver to the viewer: the viewer
    imports ``mav.shared`` and itself, never the evolver, the studies, the envs, ``mav.cli`` or ``mav``;
    and the 6-DoF flight model (``mav.transfer``, itself on the shared model only), whose flight of
    an epoch it draws beside the kinematic one (``viewer.six_dof``)."""
    assert violations(is_viewer, lambda t: is_mav(t) and not (is_shared(t) or is_viewer(t) or is_transfer(t))) == []


def test_envs_import_only_the_shared_model():
    """The Gymnasium and PettingZoo environments run on the shared kernel and nothing else."""
    assert violations(is_envs, lambda t: is_mav(t) and not (is_shared(t) or is_envs(t))) == []


def is_transfer(name: str) -> bool:
    return name == "mav.transfer" or name.startswith("mav.transfer.")


def test_transfer_imports_only_the_shared_model():
    """The 6-DoF flight model (docs/model.md §13) flies individuals on the shared model and JSBSim:
    it imports ``mav.shared`` and itself, nothing of the evolver, the studies, the viewer or the envs."""
    assert any(is_transfer(n) for n, _ in modules())
    assert violations(is_transfer, lambda t: is_mav(t) and not (is_shared(t) or is_transfer(t))) == []


def test_evolver_never_imports_the_studies_or_the_viewer():
    """The studies drive the evolver's runs; the engine knows nothing of them (nor of the viewer)."""
    assert violations(is_evolver, lambda t: is_studies(t) or is_viewer(t)) == []


def test_studies_never_import_the_viewer():
    assert violations(is_studies, is_viewer) == []


@pytest.mark.parametrize("other", [is_evolver, is_viewer, is_studies, is_transfer],
                         ids=["evolver", "viewer", "studies", "transfer"])
def test_shared_imports_no_program(other):
    """``mav.shared`` is the model every program uses, and depends on none of them."""
    assert violations(is_shared, other) == []


def test_shared_never_imports_the_package_root():
    """No ``import mav`` or ``from mav import ...`` inside ``mav.shared``: the package root re-exports
    from every program, so shared code that reads it depends on all of them (and on import order).
    Importing a submodule (``import mav.shared.config``) is fine: that is the shared model itself."""
    assert violations(is_shared, lambda t: t == "mav") == []


# ----------------------------------------------------------------------------- the run directory's one owner


def _names(tree: ast.AST) -> set[str]:
    """Every name and attribute a module's code uses (``CHECKPOINT``, ``run.history_path``, ``csv.reader``)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            out.add(node.id)
        elif isinstance(node, ast.Attribute):
            out.add(node.attr)
            if isinstance(node.value, ast.Name):
                out.add(f"{node.value.id}.{node.attr}")
    return out


def _modules_using(file_names: set[str], readers: set[str]) -> list[str]:
    """Modules whose code names one of a run file's names and calls one of ``readers``."""
    found = []
    for name, path in modules():
        used = _names(ast.parse(path.read_text(encoding="utf-8")))
        if used & file_names and used & readers:
            found.append(name)
    return found


def test_the_package_has_one_lock_class():
    """Every writer of a run directory takes ``mav.shared.rundir.lock.RunLock`` (one rule, docs/model.md §9)."""
    locks = [f"{name}.{node.name}" for name, path in modules()
             for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
             if isinstance(node, ast.ClassDef) and node.name.endswith("Lock")]
    assert locks == ["mav.shared.rundir.lock.RunLock"]


def test_the_package_has_one_history_reader():
    readers = _modules_using({"HISTORY", "history_path"}, {"csv.reader", "csv.DictReader"})
    assert readers == ["mav.shared.rundir.history"]


def test_the_package_has_one_checkpoint_reader():
    readers = _modules_using({"CHECKPOINT", "checkpoint_path"}, {"json.loads", "json.load"})
    assert readers == ["mav.shared.rundir.checkpoint"]


def test_the_run_directory_imports_no_program_and_compat_imports_nothing_of_mav():
    """``mav.shared.rundir`` is read by the evolver, the studies and the viewer; ``mav.shared.compat``
    is a leaf that every reader of an old format may call."""
    assert violations(lambda n: n.startswith("mav.shared.rundir"), lambda t: not is_shared(t) and t.startswith("mav")) == []
    assert violations(lambda n: n == "mav.shared.compat", lambda t: t == "mav" or t.startswith("mav.")) == []


def test_no_source_file_is_over_600_lines_and_the_evolvers_entry_point_is_under_250():
    """A file that grows past 600 lines holds more than one job: split it (issue 24; the functions'
    complexity is held by ``radon cc``, under 26 for every function when this was written)."""
    long = {name: n for name, path in modules()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > 600}
    assert long == {}
    assert len((PACKAGE / "evolver" / "run.py").read_text(encoding="utf-8").splitlines()) < 250
