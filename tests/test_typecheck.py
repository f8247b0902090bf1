"""scripts/typecheck.py builds the installed layout for mypy and maps paths back; the config
holds every core and planner package to the strict flags (mypy itself runs in .ci/run)."""

from __future__ import annotations

import importlib.util
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("typecheck", ROOT / "scripts" / "typecheck.py")
typecheck = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(typecheck)

STRICT_FLAGS = {
    "disallow_any_generics", "disallow_subclassing_any", "disallow_untyped_calls", "disallow_untyped_defs",
    "disallow_incomplete_defs", "check_untyped_defs", "disallow_untyped_decorators", "warn_unused_ignores",
    "strict_equality", "extra_checks",
}  # fmt: skip
"""mypy --strict's per-module flags (warn_return_any left out: pyproject.toml says why)."""


def _overrides() -> list[dict]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["mypy"]["overrides"]


def _settings(module: str) -> dict:
    """The flags mypy applies to ``module``: globs first, then the longer patterns, concrete names last."""
    out: dict = {}
    matching = [o for o in _overrides() for p in o["module"] if fnmatch(module, p) or module == p]
    for o in sorted(
        matching, key=lambda o: max(len(p) for p in o["module"] if fnmatch(module, p) or module == p)
    ):
        out.update({k: v for k, v in o.items() if k != "module"})
    return out


def test_the_tree_is_the_installed_layout(tmp_path):
    for folder in ("optcal/files", "planners/design", "reports"):
        (tmp_path / folder).mkdir(parents=True)
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "optcal" / "__pycache__").mkdir()
    package = typecheck.build_tree(tmp_path, tmp_path / "cache" / "tree")
    assert sorted(p.name for p in package.iterdir()) == ["files", "planners", "reports"]
    assert (package / "planners").resolve() == (tmp_path / "planners").resolve()
    assert (package / "reports").resolve() == (tmp_path / "reports").resolve()
    assert (package / "planners" / "design" / "__init__.py").is_file()
    typecheck.build_tree(tmp_path, tmp_path / "cache" / "tree")  # again: the old tree replaced


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("optcal/planners/pool/candidates.py:3: error: x", "planners/pool/candidates.py:3: error: x"),
        ("optcal/reports/verdict.py:9: note: y", "reports/verdict.py:9: note: y"),
        ("optcal/files/units.py:1: error: z", "optcal/files/units.py:1: error: z"),
        (
            "Found 1 error in 1 file (checked 2 source files)",
            "Found 1 error in 1 file (checked 2 source files)",
        ),
    ],
)
def test_paths_are_mapped_back_to_the_repository(line, expected):
    assert typecheck.repository_path(line) == expected


def test_every_core_and_planner_package_is_held_to_the_strict_flags():
    core = [p.name for p in (ROOT / "optcal").iterdir() if (p / "__init__.py").is_file() and p.name != "app"]
    planner = [p.name for p in (ROOT / "planners").iterdir() if (p / "__init__.py").is_file()]
    modules = [f"optcal.{c}.any_module" for c in core] + [f"optcal.planners.{p}.any_module" for p in planner]
    modules += ["optcal", "optcal.errors", "optcal.planners"]
    assert len(modules) >= 20  # the folders were found
    for module in modules:  # the session's folder too (issue 24: typed since its merge)
        settings = _settings(module)
        missing = sorted(f for f in STRICT_FLAGS if settings.get(f) is not True)
        assert not missing and settings.get("implicit_reexport") is False, f"{module}: not strict ({missing})"


def test_the_application_layer_and_the_reports_are_checked_in_basic_mode():
    for module in ("optcal.app.plan_job", "optcal.reports.verdict"):
        settings = _settings(module)
        assert not settings.get("ignore_errors") and not any(settings.get(f) for f in STRICT_FLAGS)


def test_no_module_has_its_errors_ignored():
    """Issue 24's files, excluded until its merge, are checked like the rest: no override ignores errors."""
    assert not [o["module"] for o in _overrides() if o.get("ignore_errors")]
    for module in ("optcal.planners.session.session_chaining", "optcal.planners.plan.session_plan"):
        assert not [f for f in STRICT_FLAGS if _settings(module).get(f) is not True], module
    assert not _settings("optcal.app.next_job").get("ignore_errors")
