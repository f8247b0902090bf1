"""The layers hold, read from the source (:mod:`tests.source_rules`): core < planners < reports < app.

Every rule is also run on a planted tree in ``tmp_path`` with one violation, which it must find,
and the scans assert how many files they read, so no rule passes by reading nothing.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests import source_rules as rules

ROOT = Path(__file__).resolve().parents[1]


def test_the_scan_reads_every_source_file():
    mods = rules.modules(ROOT)
    on_disk = sum(1 for f in rules.FOLDERS for _ in (ROOT / f).rglob("*.py"))
    assert len(mods) == on_disk and len(mods) > 100
    assert {rules.layer(m.name) for m in mods} == {"core", "planners", "reports", "app"}


def test_a_layer_imports_no_layer_above_it():
    assert rules.layer_violations(ROOT) == []


def test_the_application_layer_uses_all_three():
    used = {
        rules.layer(imp.module)
        for m in rules.modules(ROOT)
        if rules.layer(m.name) == "app"
        for imp in rules.imports(m)
    }
    assert {"core", "planners", "reports"} <= used


def _plant(root: Path, files: dict[str, str]) -> Path:
    for folder in rules.FOLDERS:
        (root / folder).mkdir(parents=True, exist_ok=True)
        (root / folder / "__init__.py").touch()
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return root


@pytest.mark.parametrize(
    ("rel", "text", "found"),
    [
        # a lazy, relative import from the core into the application layer
        ("optcal/kin/chain.py", "def f():\n    from ..app import jobs\n", "optcal.app"),
        # a core module reaching the planner by its installed name
        ("optcal/kin/chain.py", "from optcal.planners.pool import workspace\n", "optcal.planners"),
        # the planner reaching the reports through import_module
        ("planners/pool/x.py", "import importlib\nimportlib.import_module('optcal.reports.page')\n", "optcal.reports"),
        # the facade's eager imports run whenever the core is imported: they obey the core's rule
        ("optcal/__init__.py", "from optcal.app import jobs\n", "optcal.app"),
    ],
)
def test_the_layer_rule_finds_a_planted_violation(tmp_path, rel, text, found):
    root = _plant(tmp_path, {"optcal/app/jobs.py": "", "optcal/kin/__init__.py": "",
                             "planners/pool/__init__.py": "", "reports/page.py": "", rel: text})
    bad = rules.layer_violations(root)
    assert len(bad) == 1 and found in bad[0], bad


def test_the_facades_lazy_calls_may_reach_the_application_layer(tmp_path):
    root = _plant(tmp_path, {"optcal/app/jobs.py": "",
                             "optcal/__init__.py": "def __getattr__(name):\n    from optcal.app import jobs\n"})
    assert rules.layer_violations(root) == []


def test_importing_optcal_and_calibrating_loads_neither_planner_nor_reports():
    code = (
        "import sys, optcal; from optcal.solvers.calibration import solve_calibration; import optcal.files.setup_file; "
        "print(sorted({m for m in sys.modules if m.startswith(('optcal.planners', 'optcal.reports', 'optcal.app'))}"
        " | ({'matplotlib'} & set(sys.modules))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["[]"]


# ---------------------------------------------------------------- size, private names, cycles

def test_no_module_over_400_lines():
    assert rules.long_modules(ROOT) == []


def test_no_function_over_80_lines():
    assert rules.long_functions(ROOT) == []


def test_no_private_name_is_imported_from_another_module():
    assert rules.private_imports(ROOT) == []


def test_no_import_cycle():
    assert rules.import_cycles(ROOT) == []


def _lines(n: int, indent: str = "") -> str:
    return "".join(f"{indent}x{k} = {k}\n" for k in range(n))


def test_the_size_rules_find_a_planted_module_and_function(tmp_path):
    root = _plant(
        tmp_path,
        {
            "optcal/kin/long.py": _lines(401),
            "optcal/kin/just.py": _lines(400),
            "planners/pool/f.py": "def long():\n" + _lines(80, "    ") + "\n\ndef just():\n" + _lines(79, "    "),
        },
    )
    assert rules.long_modules(root) == ["optcal/kin/long.py: 401 lines"]
    assert rules.long_functions(root) == ["planners/pool/f.py:1 long: 81 lines"]


def test_the_private_name_rule_finds_a_planted_import(tmp_path):
    root = _plant(
        tmp_path,
        {
            "optcal/kin/__init__.py": "",
            "optcal/kin/chain.py": "_helper = 1\n__version__ = 2\n",
            "optcal/kin/user.py": "from optcal.kin.chain import __version__\nfrom .chain import _helper as h\n",
            "reports/page.py": "def f():\n    from optcal.kin.chain import _helper\n",
        },
    )
    assert rules.private_imports(root) == [
        "optcal/kin/user.py:2 takes optcal.kin.chain._helper",
        "reports/page.py:2 takes optcal.kin.chain._helper",
    ]


def test_the_cycle_rule_finds_a_planted_circle_but_not_a_type_only_import(tmp_path):
    type_only = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from optcal.kin import a\n"
    root = _plant(
        tmp_path,
        {
            "optcal/kin/__init__.py": "",
            "optcal/kin/a.py": "from optcal.kin import b\n",
            "optcal/kin/b.py": "def f():\n    from optcal.kin.c import g\n",  # lazy: still runs
            "optcal/kin/c.py": "from optcal.kin.a import x\n",
            "optcal/kin/d.py": "from optcal.kin import e\n",
            "optcal/kin/e.py": type_only.replace("import a", "import d"),
        },
    )
    assert rules.import_cycles(root) == [["optcal.kin.a", "optcal.kin.b", "optcal.kin.c"]]


def test_a_file_edited_between_two_scans_is_read_again(tmp_path):
    """The scans share one parse of the same texts (tests/source_rules.py): an edit is a new text."""
    root = _plant(tmp_path, {"optcal/kin/chain.py": "x = 1\n", "optcal/app/jobs.py": ""})
    assert rules.layer_violations(root) == [] and rules.import_cycles(root) == []
    (root / "optcal/kin/chain.py").write_text("from optcal.app import jobs\n")
    assert rules.layer_violations(root) == ["optcal/kin/chain.py:1 (core) imports optcal.app.jobs (app)"]
    (root / "optcal/app/jobs.py").write_text("from optcal.kin import chain\n")
    assert rules.import_cycles(root) == [["optcal.app.jobs", "optcal.kin.chain"]]
