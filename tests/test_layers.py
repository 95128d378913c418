"""The packages depend on each other in one direction only (docs/architecture.md, "Layers").

Every import in every module, lazy ones inside functions included, is read
with ``ast``: a module may import its own package and the packages below it,
never one above.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Lowest first. A package may import any package of a lower rank, and its own.
LAYERS: list[tuple[str, ...]] = [
    ("server.registry", "server.clock", "server.settings"),
    ("server.sim",),
    ("server.planners",),
    ("server.humans",),
    ("server.study",),
    ("server.store",),
    ("analysis",),
    ("server.api", "server.realtime"),
    ("server.bots",),
    ("server.reproduce",),
    ("server.cli",),
]
# Within a rank that is allowed by the list, these arrows are still refused: the
# store keeps records and reads them back; it runs no simulated human.
FORBIDDEN = {("server.store", "server.humans")}
# The route modules are peers: what two of them share lives in deps, schemas or limits.
ROUTES = {"server.api.participant", "server.api.experimenter", "server.api.realtime",
          "server.api.pages"}  # fmt: skip


def _package(module: str) -> str | None:
    for layer in LAYERS:
        for package in layer:
            if module == package or module.startswith(package + "."):
                return package
    return None


def _rank(package: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if package in layer)


def _imports(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # ``from server import humans`` names a package through its parent.
            found += [(f"{node.module}.{a.name}", node.lineno) for a in node.names]
    return found


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def violations() -> list[str]:
    bad = []
    for path in sorted([*ROOT.glob("server/**/*.py"), *ROOT.glob("analysis/**/*.py")]):
        here = _module(path)
        if here == "server":  # the package itself holds only its version and numpy's pin
            continue
        own = _package(here)
        assert own is not None, f"{here} belongs to no layer; add it to LAYERS"
        for target, line in _imports(path):
            other = _package(target)
            if other is None or other == own:
                continue
            where = f"{path.relative_to(ROOT)}:{line}: {here} imports {target}"
            if _rank(other) > _rank(own) or (own, other) in FORBIDDEN:
                bad.append(where)
        for target, line in _imports(path):
            if here in ROUTES and any(
                target == r or target.startswith(r + ".") for r in ROUTES - {here}
            ):
                bad.append(f"{path.relative_to(ROOT)}:{line}: route {here} imports {target}")
    return bad


def test_no_package_imports_one_above_it_and_no_route_module_imports_another():
    assert violations() == []


def test_the_layer_check_sees_lazy_imports_and_imports_through_a_parent(tmp_path):
    source = "def f():\n    from server import humans\n    import analysis.curves\n"
    path = tmp_path / "m.py"
    path.write_text(source)
    assert [t for t, _ in _imports(path)] == ["server.humans", "analysis.curves"]


def test_the_architecture_page_lists_the_layers_this_test_checks():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = text.split("## Layers", 1)[1].split("```")[1]
    ranks = []
    for line in block.strip("\n").split("\n"):
        if line.startswith(" "):  # a description's second line
            continue
        names = re.split(r"\s{2,}", line.strip())[0].split(",")
        ranks.append(tuple(n.strip().removesuffix(".py").replace("/", ".") for n in names))
    assert [r for r in ranks if r != ("study_web",)] == LAYERS
