"""A command's outputs are one transaction: all files or none, never over an input or a special file."""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from optcal.app import output_set
from optcal.app.cli import main
from optcal.app.output_manifest import read_manifest
from optcal.app.output_set import LOCK_NAME, MANIFEST_NAME, write_output_set
from optcal.errors import OutputError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ROOT = EXAMPLES.parent


def _leftovers(folder: Path) -> list[str]:
    """Staging folders left beside or inside the output folders under ``folder``."""
    return sorted(p.name for p in folder.rglob("*") if ".staging-" in p.name)


def test_a_new_folder_appears_whole_with_umask_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        written = write_output_set(tmp_path / "out", {"a.txt": "A", "figures/b.png": b"\x89PNG"})
    finally:
        os.umask(old)
    assert [p.name for p in written] == ["a.txt", "b.png"]
    assert (tmp_path / "out" / "a.txt").read_text() == "A"
    assert stat.S_IMODE((tmp_path / "out" / "a.txt").stat().st_mode) == 0o644
    assert read_manifest(tmp_path / "out") == {"a.txt": ["a.txt", "figures/b.png"]}
    assert _leftovers(tmp_path) == []


def test_special_files_existing_files_and_inputs_are_never_replaced(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    fifo = out / "a.txt"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="not a regular file"):
        write_output_set(out, {"a.txt": "A"})
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    (tmp_path / "file").write_text("keep")
    with pytest.raises(OutputError, match="is not a folder"):
        write_output_set(tmp_path / "file", {"a.txt": "A"})
    data = out / "data.csv"
    data.write_text("measurements")
    with pytest.raises(OutputError, match="one of this command's inputs"):
        write_output_set(out, {"data.csv": "offsets"}, inputs=(str(data),))
    assert data.read_text() == "measurements" and (tmp_path / "file").read_text() == "keep"


def test_a_failure_while_staging_leaves_the_folder_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "out"
    write_output_set(out, {"a.txt": "old a", "b.txt": "old b"})
    calls = []

    def full_disk(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(output_set.os, "fsync", full_disk)
    with pytest.raises(OutputError, match="No space left on device; free some space"):
        write_output_set(out, {"a.txt": "new a", "b.txt": "new b"})
    assert (out / "a.txt").read_text() == "old a" and (out / "b.txt").read_text() == "old b"
    assert _leftovers(tmp_path) == [] and not (out / LOCK_NAME).exists()


def test_a_second_run_removes_the_first_runs_files_it_does_not_write(tmp_path):
    out = tmp_path / "out"
    write_output_set(out, {"score.json": "{}", "add.csv": "pose"})
    (out / "mine.txt").write_text("the user's")
    write_output_set(out, {"score.json": "{}"})
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "mine.txt", "score.json"]


def test_a_lock_held_by_a_live_run_refuses_and_any_other_lock_file_is_taken_over(tmp_path):
    """The lock is the kernel's, held as long as its run lives: a lock file naming a live but unrelated
    process (pid 1, a pid reused after a crash) or a process that is gone does not block."""
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom pathlib import Path\nfrom optcal.app.folder_lock import folder_lock\n"
         f"with folder_lock(Path({str(out)!r})):\n    print('held', flush=True)\n    time.sleep(60)\n"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=rf"another optcal run \(process {holder.pid}\)"):
            write_output_set(out, {"a.txt": "A"})
        assert not (out / "a.txt").exists()
    finally:
        holder.kill()
        holder.wait()
    for stale in ("1\n", f"{2**22 + 4321}\n", "not a pid\n", ""):  # alive but unrelated; gone; unreadable
        (out / LOCK_NAME).write_text(stale)
        write_output_set(out, {"a.txt": stale})
        assert (out / "a.txt").read_text() == stale and not (out / LOCK_NAME).exists()


def test_an_existing_folder_is_staged_inside_itself_so_a_mount_point_or_a_read_only_parent_works(tmp_path, monkeypatch):
    """A new folder is staged beside itself (it appears whole); an existing one inside itself: on its own file
    system (an empty mount point: no rename across devices) and writable where its parent is not."""
    seen = []
    real = output_set.tempfile.mkdtemp
    monkeypatch.setattr(output_set.tempfile, "mkdtemp", lambda **kw: seen.append(Path(kw["dir"])) or real(**kw))
    out = tmp_path / "mount"
    write_output_set(out, {"a.txt": "new"})
    write_output_set(out, {"a.txt": "again"})
    assert seen == [tmp_path, out] and (out / "a.txt").read_text() == "again" and _leftovers(tmp_path) == []
    if os.geteuid() == 0:
        return  # root writes into a read-only folder anyway
    parent = tmp_path / "read_only"
    (parent / "out").mkdir(parents=True)
    parent.chmod(0o555)
    try:
        write_output_set(parent / "out", {"a.txt": "A", "figures/b.png": b"png"})
        assert (parent / "out" / "a.txt").read_text() == "A" and _leftovers(parent) == []
        with pytest.raises(OutputError, match="Permission denied; check the permissions"):
            write_output_set(parent / "new", {"a.txt": "A"})  # a new folder there cannot be made: said so
    finally:
        parent.chmod(0o755)


def test_a_command_removes_only_its_own_earlier_files_never_another_commands(tmp_path):
    """Each command's run is known by its principal file: rerun, its stale files go; another command
    writing into the same folder (compare --out into a calibration's folder) removes nothing of it."""
    out = tmp_path / "out"
    calibration = {"calibration.json": "{}", "offsets.csv": "q", "report.html": "<html>"}
    write_output_set(out, calibration)
    write_output_set(out, {"compare.json": "{}"})
    write_output_set(out, {"score.json": "{}", "add.csv": "pose"})
    assert {p.name for p in out.iterdir()} == {MANIFEST_NAME, *calibration, "compare.json", "score.json", "add.csv"}
    write_output_set(out, {"calibration.json": "{}", "offsets.csv": "q"})  # rerun without --report
    write_output_set(out, {"score.json": "{}"})  # rerun without --add
    assert {p.name for p in out.iterdir()} == {MANIFEST_NAME, "calibration.json", "offsets.csv", "compare.json", "score.json"}
    assert read_manifest(out) == {
        "compare.json": ["compare.json"], "calibration.json": ["calibration.json", "offsets.csv"], "score.json": ["score.json"]
    }
    (out / MANIFEST_NAME).write_text("calibration.json\noffsets.csv\nold.csv\n")  # an earlier optcal's manifest
    (out / "old.csv").write_text("stale")
    write_output_set(out, {"calibration.json": "{}", "offsets.csv": "q"})
    assert not (out / "old.csv").exists() and (out / "compare.json").exists()


def test_compare_into_a_calibration_folder_leaves_the_calibration_as_it_was(tmp_path, capsys):
    cal = tmp_path / "cal"
    argv = ["calibrate", "--setup", str(EXAMPLES / "setup.toml"), "--data"]
    assert main([*argv, str(EXAMPLES / "measurements.csv"), "--out", str(cal)]) == 0
    assert main([*argv, str(EXAMPLES / "measurements_plan.csv"), "--out", str(tmp_path / "cal2")]) == 0  # another session
    before = {p.name: p.read_bytes() for p in cal.iterdir() if p.name != MANIFEST_NAME}
    assert main(["compare", str(tmp_path / "cal2"), str(cal), "--out", str(cal)]) == 0, capsys.readouterr().err
    after = {p.name: p.read_bytes() for p in cal.iterdir() if p.name not in (MANIFEST_NAME, "compare.json")}
    assert after == before and (cal / "compare.json").exists()


def test_sigterm_mid_write_leaves_no_partial_set(tmp_path):
    out = tmp_path / "out"
    code = f"""
import os, signal
from optcal.app import output_set
write = output_set.write_output_set
write({str(out)!r}, {{"a.txt": "old a", "b.txt": "old b"}})
n = []
real = os.fsync
def slow(fd):
    n.append(fd)
    if len(n) == 2:
        os.kill(os.getpid(), signal.SIGTERM)
    real(fd)
output_set.os.fsync = slow
try:
    write({str(out)!r}, {{"a.txt": "new a", "b.txt": "new b", "c.txt": "new c"}})
except KeyboardInterrupt:
    raise SystemExit(143)
"""
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 143, run.stderr
    assert (out / "a.txt").read_text() == "old a" and (out / "b.txt").read_text() == "old b"
    assert not (out / "c.txt").exists() and not (out / LOCK_NAME).exists() and _leftovers(tmp_path) == []


def test_commands_refuse_to_overwrite_their_inputs(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    data = d / "offsets.csv"
    data.write_bytes((EXAMPLES / "measurements.csv").read_bytes())
    setup = str(EXAMPLES / "setup.toml")
    rc = main(["calibrate", "--setup", setup, "--data", str(data), "--out", str(d)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "one of this command's inputs" in err
    assert data.read_bytes() == (EXAMPLES / "measurements.csv").read_bytes()
    plan = d / "p.csv"
    plan.write_bytes((EXAMPLES / "plan.csv").read_bytes())
    rc = main(
        ["simulate", "--setup", setup, "--plan", str(plan), "--truth", str(EXAMPLES / "truth.toml"), "--out", str(plan)]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "one of this command's inputs" in err
    assert plan.read_bytes() == (EXAMPLES / "plan.csv").read_bytes()
    assert sorted(p.name for p in d.iterdir()) == ["offsets.csv", "p.csv"]


def test_simulate_touches_nothing_else_in_the_folder_it_writes_into(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    for name in ("m1.csv", "m2.csv"):
        rc = main(
            [
                "simulate",
                "--setup",
                str(EXAMPLES / "setup.toml"),
                "--plan",
                str(EXAMPLES / "plan.csv"),
                "--truth",
                str(EXAMPLES / "truth.toml"),
                "--out",
                str(tmp_path / name),
            ]
        )
        assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m1.csv", "m2.csv", "notes.txt"]


def test_sigint_is_one_line_not_a_traceback(monkeypatch, capsys):
    import optcal.app.cli as cli
    import optcal.app.commands.demo_commands as demo_commands

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_commands, "_cmd_models", interrupted)
    assert cli.main(["models"]) == 130
    assert capsys.readouterr().err == "optcal: interrupted\n"
    assert signal.getsignal(signal.SIGTERM) is not None
