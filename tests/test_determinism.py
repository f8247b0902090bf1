"""Same inputs and seed: byte-identical files, whatever the machine's load (iteration limits, no clock)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from optcal.app.cli import main
from optcal.planners.design import design_memo

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _plan(out: Path) -> dict[str, bytes]:
    design_memo.clear()  # each run computes its design (a process remembers them: design_memo.py)
    rc = main(
        ["plan", "--setup", str(EXAMPLES / "setup.toml"), "--poses", "12", "--pool", "800", "--seed", "3",
         "--sweep", "10:13", "--out", str(out)]
    )
    assert rc == 0
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


@pytest.mark.slow  # two plans through the session's chaining (issue 24 rewrites it), one under load
def test_two_plans_with_one_seed_are_byte_identical_even_under_cpu_load(tmp_path):
    quiet = _plan(tmp_path / "quiet")
    burners = [
        subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 60: pass"])
        for _ in range(2)
    ]
    try:
        loaded = _plan(tmp_path / "loaded")
    finally:
        for b in burners:
            b.kill()
            b.wait()
    assert set(quiet) == set(loaded) >= {"plan.csv", "plan.json", "sweep.csv"}
    for name in quiet:
        assert quiet[name] == loaded[name], f"{name} differs between a quiet and a loaded run"
