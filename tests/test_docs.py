"""The README and the docs must not drift from the code: their commands parse, their Python runs."""

import re
import shlex
from pathlib import Path

import pytest

from optcal.app.cli import _parser
from tests import source_rules as rules

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PAGES = {p.relative_to(ROOT).as_posix(): p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]}


def test_readme_starts_with_the_two_setup_commands():
    first_block = re.search(r"```bash\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert first_block == [
        "bash scripts/bootstrap.sh && .venv/bin/optcal demo",
        "bash scripts/bootstrap.sh && .venv/bin/python -m pytest -q",
    ]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "bash scripts/bootstrap.sh" in ci and ".venv/bin/python -m pytest -q" in ci


def test_the_readme_is_a_front_door_that_links_every_docs_page():
    assert len(README.splitlines()) <= 300
    linked = set(re.findall(r"\]\((docs/[\w.-]+\.md)\)", README))
    assert linked == {p for p in PAGES if p.startswith("docs/")}
    assert (ROOT / "LICENSE").exists() and (ROOT / "CHANGELOG.md").exists()


def _commands(text: str) -> list[str]:
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith(".venv/bin/optcal "):
                    out.append(part[len(".venv/bin/optcal ") :])
    return out


def test_every_optcal_command_in_the_docs_parses():
    """Each command line of a bash block is read by the real parser (flags, choices, values)."""
    parser = _parser()
    commands = [c for text in PAGES.values() for c in _commands(text)]
    assert len(commands) >= 15
    for cmd in commands:
        try:
            parser.parse_args(shlex.split(cmd.split("#")[0]))
        except SystemExit as err:  # argparse exits on a flag it does not know
            pytest.fail(f"`optcal {cmd}` does not parse (exit {err.code})")


@pytest.mark.parametrize("page", sorted(PAGES))
def test_files_and_pages_the_docs_name_exist(page):
    text = PAGES[page]
    for rel in re.findall(r"(?<![\w/])((?:examples|benchmarks|scripts|docs|tests)/[\w./-]+\.\w+)", text):
        assert (ROOT / rel).exists(), f"{page} names {rel}"
    for rel in re.findall(r"(?<![\w/])((?:optcal|planners|reports)/[\w/]+\.py)", text):
        assert (ROOT / rel).exists(), f"{page} names {rel}"
    base = (ROOT / page).parent
    for link in re.findall(r"\]\(([\w./-]+\.md)\)", text):
        assert (base / link).exists(), f"{page} links {link}"


def test_the_architecture_page_names_every_module():
    text = PAGES["docs/architecture.md"]
    missing = [
        m.path.relative_to(ROOT).as_posix()
        for m in rules.modules(ROOT)
        if m.path.name != "__init__.py" and f"  {m.path.name} " not in text
    ]
    assert missing == []


def _python_blocks(page: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGES[page], re.S)


# the README's tour plans a session (its chaining is the slow part until issue 24 lands): marked slow
_PYTHON_PAGES = [
    pytest.param(page, marks=pytest.mark.slow) if page == "README.md" else page
    for page in sorted(PAGES)
    if _python_blocks(page)
]


def test_the_pages_with_python_blocks_are_the_ones_run():
    assert "README.md" in {p if isinstance(p, str) else p.values[0] for p in _PYTHON_PAGES}
    assert len(_PYTHON_PAGES) >= 2


@pytest.mark.parametrize("page", _PYTHON_PAGES)
def test_the_python_blocks_of_the_docs_run(page, tmp_path):
    """Every ```python block of a page runs as written (a scratch folder with the examples)."""
    import os
    import subprocess
    import sys

    (tmp_path / "examples").symlink_to(ROOT / "examples")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    for code in _python_blocks(page):
        run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env)
        assert run.returncode == 0, f"a python block of {page} failed:\n{run.stderr[-3000:]}"
    if page == "README.md":
        written = {p.name for p in (tmp_path / "out" / "readme").rglob("*") if p.is_file()}
        assert {"plan.csv", "plan.json", "calibration.json", "offsets.csv", "calibrated.urdf"} <= written
