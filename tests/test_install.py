"""What each install declares: the packaged code imports only what its install brings.

`make run` installs the package alone (``pip install -e .``), the tests its test extras;
a module the serving code imports that only the test extras name works in the tests and
fails for the experimenter (``influence bots`` did, for httpx). This tree's pyproject.toml
is read, not the installed metadata, which is that of whatever tree was installed.
"""

from __future__ import annotations

import ast
import importlib.metadata as metadata
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = ("server", "analysis", "bench")  # [tool.setuptools.packages.find] include
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def _names(requirements: list[str]) -> set[str]:
    return {canonicalize_name(Requirement(r).name) for r in requirements}


def _closure(direct: set[str]) -> set[str]:
    """``direct`` and what they require in turn, as installed (no extras of theirs)."""
    seen, todo = set(), list(direct)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue
        for r in map(Requirement, requires):
            if r.marker is None or r.marker.evaluate({"extra": ""}):
                todo.append(canonicalize_name(r.name))
    return seen


def _imported_distributions() -> dict[str, list[str]]:
    """Distribution -> the packaged modules importing it (lazy imports in functions too)."""
    providers = metadata.packages_distributions()
    found: dict[str, list[str]] = {}
    for package in PACKAGED:
        for path in sorted((ROOT / package).glob("**/*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    tops = [a.name.partition(".")[0] for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    tops = [node.module.partition(".")[0]]
                else:
                    continue
                for top in tops:
                    if top in sys.stdlib_module_names or top in PACKAGED or top == "__future__":
                        continue
                    for dist in providers.get(top, [top]):
                        where = f"{path.relative_to(ROOT)}:{node.lineno}"
                        found.setdefault(canonicalize_name(dist), []).append(where)
    return found


def test_httpx_is_a_dependency_of_the_serving_install_not_only_of_the_tests():
    assert "httpx" in _names(PROJECT["dependencies"])


def test_every_import_of_the_packaged_code_is_in_the_serving_install_or_a_feature_extra():
    serving = _closure(_names(PROJECT["dependencies"]))
    # The optional features' extras (`influence calibrate`, `--scheduler`) may bring their
    # own imports, made lazily where the feature starts; the test extras may not.
    extras = {
        name: _closure(_names(reqs))
        for name, reqs in PROJECT["optional-dependencies"].items()
        if name != "test"
    }
    missing = {
        dist: where
        for dist, where in _imported_distributions().items()
        if dist not in serving and not any(dist in brought for brought in extras.values())
    }
    assert missing == {}
