"""One package in site-packages: ``optcal``, with the planner and the reports inside it."""

from __future__ import annotations

import tomllib
from pathlib import Path

from tests import source_rules as rules

ROOT = Path(__file__).resolve().parents[1]


def test_every_source_folder_is_an_installed_package_and_nothing_else_is():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    folders = {
        ".".join([rules.FOLDERS[p.relative_to(ROOT).parts[0]], *p.parent.relative_to(ROOT).parts[1:]])
        for folder in rules.FOLDERS
        for p in (ROOT / folder).rglob("__init__.py")
    }
    assert set(config["packages"]) == folders
    assert {p.split(".")[0] for p in config["packages"]} == {"optcal"}
    assert config["package-dir"] == {"optcal": "optcal", "optcal.planners": "planners", "optcal.reports": "reports"}


def test_the_planner_and_the_reports_import_under_optcal():
    import optcal.planners
    import optcal.reports

    assert Path(optcal.planners.__file__).parent == ROOT / "planners"
    assert Path(optcal.reports.__file__).parent == ROOT / "reports"
