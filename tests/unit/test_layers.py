"""The package's layers: data flows one way, and nothing dodges that with a late import.

The layer order is the design of ``hmt_mj/`` (README "Layout"): a module may import from its
own layer and the layers below it, never from one above. ``sim`` and ``controllers`` share a
layer and must not import each other (the loop takes any controller through
``hmt_mj.interface``). Controllers see the rig only through the interface and the closed-form
physics. Every import of an hmt_mj module sits at module level: an import inside a function
hides a dependency (and usually a cycle) from the reader.

The check reads the source tree (``hmt_mj/`` and the top-level ``controllers/``, which ships as
``hmt_mj.controllers``), so it fails on the commit that adds an upward import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

LAYERS: tuple[tuple[str, ...], ...] = (
    ("hmt_mj.errors", "hmt_mj.units", "hmt_mj.resources"),
    ("hmt_mj.params",),
    ("hmt_mj.physics",),
    ("hmt_mj.interface",),
    ("hmt_mj.plant",),
    ("hmt_mj.sim", "hmt_mj.controllers"),
    ("hmt_mj.io",),
    ("hmt_mj.analysis",),
    ("hmt_mj.experiments",),
    ("hmt_mj.diagnosis",),
    ("hmt_mj.sweep",),
    ("hmt_mj.cli",),
)
"""Bottom to top. Each entry is a module or a package (with everything below it)."""

INDEPENDENT = ("hmt_mj.sim", "hmt_mj.controllers")
"""One layer, two packages that must not import each other."""

CONTROLLERS_MAY_IMPORT = ("hmt_mj.errors", "hmt_mj.units", "hmt_mj.params", "hmt_mj.physics",
                          "hmt_mj.interface", "hmt_mj.controllers")
"""The TCU's world: its interface, the parameter set and the closed-form physics."""


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "controllers":
        parts = ["hmt_mj", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _sources() -> list[Path]:
    # hmt_mj/controllers is a link to the top-level controllers/ (so that a source checkout
    # imports like the installed package): read those files once, under controllers/
    link = ROOT / "hmt_mj" / "controllers"
    files = [f for f in sorted((ROOT / "hmt_mj").rglob("*.py"))
             if not (link.is_symlink() and f.is_relative_to(link))]
    files += sorted((ROOT / "controllers").glob("*.py"))
    return [f for f in files if "__pycache__" not in f.parts]


_MODULES = frozenset(_module_name(f) for f in _sources())


def _layer(module: str) -> int | None:
    for i, group in enumerate(LAYERS):
        for g in group:
            if module == g or module.startswith(g + "."):
                return i
    return None


def _group(module: str) -> str | None:
    for group in LAYERS:
        for g in group:
            if module == g or module.startswith(g + "."):
                return g
    return None


class _Imports(ast.NodeVisitor):
    """Every hmt_mj import of a module: (imported module, line, inside a function?)."""

    def __init__(self, module: str, is_package: bool) -> None:
        self.module, self.is_package = module, is_package
        self.found: list[tuple[str, int, bool]] = []
        self._depth = 0

    def _nested(self, node: ast.AST) -> None:
        self._depth += 1
        self.generic_visit(node)
        self._depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _nested

    def visit_Import(self, node: ast.Import) -> None:
        for a in node.names:
            if a.name == "hmt_mj" or a.name.startswith("hmt_mj."):
                self.found.append((a.name, node.lineno, self._depth > 0))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = node.module or ""
        if node.level:
            pkg = self.module.split(".")
            pkg = pkg if self.is_package else pkg[:-1]
            pkg = pkg[: len(pkg) - (node.level - 1)]
            base = ".".join([*pkg, base] if base else pkg)
        if not (base == "hmt_mj" or base.startswith("hmt_mj.")):
            return
        for a in node.names:
            # "from hmt_mj.cli import output" imports the module hmt_mj.cli.output
            target = f"{base}.{a.name}" if f"{base}.{a.name}" in _MODULES else base
            self.found.append((target, node.lineno, self._depth > 0))


def _all_imports() -> list[tuple[str, Path, str, int, bool]]:
    out = []
    for f in _sources():
        mod = _module_name(f)
        v = _Imports(mod, f.name == "__init__.py")
        v.visit(ast.parse(f.read_text(encoding="utf-8"), filename=str(f)))
        out += [(mod, f, target, line, late) for target, line, late in v.found]
    return out


def test_every_module_has_a_layer():
    missing = [_module_name(f) for f in _sources()
               if _module_name(f) != "hmt_mj" and _layer(_module_name(f)) is None]
    assert not missing, f"modules outside every layer of LAYERS: {missing}"


def test_the_checker_sees_imports():
    # the check cannot pass vacuously: the loop imports the plant, the CLI imports the sweeps
    pairs = {(m, t.rsplit(".", 1)[0]) for m, _f, t, _l, _late in _all_imports()}
    assert ("hmt_mj.sim.loop", "hmt_mj.plant") in pairs or any(
        m == "hmt_mj.sim.loop" and t.startswith("hmt_mj.plant") for m, t in pairs)
    assert any(m.startswith("hmt_mj.cli") and t.startswith("hmt_mj.experiments")
               for m, t in pairs)


def test_no_import_from_a_layer_above():
    bad = []
    for mod, f, target, line, _late in _all_imports():
        lm, lt = _layer(mod), _layer(target)
        if mod == "hmt_mj" or lt is None:
            continue
        if lt > lm:
            bad.append(f"{f.relative_to(ROOT)}:{line}: {mod} (layer {lm}) imports {target} "
                       f"(layer {lt}, above)")
        elif lt == lm and {_group(mod), _group(target)} == set(INDEPENDENT):
            bad.append(f"{f.relative_to(ROOT)}:{line}: {mod} imports its sibling layer "
                       f"{target} (sim and controllers must stay independent)")
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_no_late_imports_of_hmt_mj():
    late = [f"{f.relative_to(ROOT)}:{line}: {mod} imports {target} inside a function"
            for mod, f, target, line, is_late in _all_imports() if is_late]
    assert not late, "late imports hide dependencies:\n" + "\n".join(late)


def test_controllers_see_only_interface_params_and_physics():
    bad = [f"{f.relative_to(ROOT)}:{line}: {target}"
           for mod, f, target, line, _late in _all_imports()
           if mod.startswith("hmt_mj.controllers")
           and not any(target == a or target.startswith(a + ".") for a in CONTROLLERS_MAY_IMPORT)]
    assert not bad, "controllers reach past their interface:\n" + "\n".join(bad)


def test_controllers_ship_inside_the_package():
    # controllers/ ships as hmt_mj.controllers (pyproject package-dir), never as a top-level
    # package of that generic name: the installed distribution's only top-level name is hmt_mj
    import importlib.metadata

    import hmt_mj.controllers.shift  # noqa: F401 (importable under the package)

    top = importlib.metadata.distribution("hmt-mj").read_text("top_level.txt")
    if top is not None:  # written by setuptools for regular and editable installs
        assert top.split() == ["hmt_mj"], f"top-level packages installed: {top.split()}"


def test_tests_and_benchmarks_import_the_controllers_as_installed():
    # a non-editable install has no top-level "controllers" package: a test or benchmark that
    # imports it passes in a source checkout and fails on a fresh machine (it did once)
    bad = []
    for folder in ("tests", "benchmarks", "examples"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"), filename=str(f))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ""] if isinstance(node, ast.ImportFrom)
                         and not node.level else [])
                bad += [f"{f.relative_to(ROOT)}:{node.lineno}: {n}" for n in names
                        if n == "controllers" or n.startswith("controllers.")]
    assert not bad, "import hmt_mj.controllers instead: " + "; ".join(bad)


@pytest.mark.parametrize("text, module, expect", [
    ("from hmt_mj.cli.output import x\n", "hmt_mj.sweep.core", "hmt_mj.cli.output"),
    ("def f():\n    from hmt_mj.params import Params\n", "hmt_mj.sim.loop", "late"),
    ("from . import stroke\n", "hmt_mj.controllers.shift", "hmt_mj.controllers.stroke"),
])
def test_the_visitor_on_known_snippets(text, module, expect):
    v = _Imports(module, False)
    v.visit(ast.parse(text))
    target, _line, late = v.found[0]
    assert (late if expect == "late" else target == expect)
