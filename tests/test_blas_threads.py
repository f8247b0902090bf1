"""The command line runs BLAS on one thread unless the user set a count (optcal/app/blas_threads.py):
numpy's and scipy's OpenBLAS load with one thread, the user's count stands, a loaded numpy is left alone."""

import json
import os
import subprocess
import sys

import pytest

from optcal.app import blas_threads

# the CLI's entry, then the libraries as a command loads them, then what they run with
PROBE = """
import json, os, sys
from optcal.app.cli import main
main(["--version"])
threads = []
if sys.argv[1] == "libraries":
    import numpy, scipy.linalg, threadpoolctl
    threads = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["internal_api"] == "openblas"]
print(json.dumps({"env": {k: os.environ.get(k) for k in NAMES}, "threads": threads}))
""".replace("NAMES", repr(blas_threads.USER_COUNTS))


def _probe(libraries: bool = False, **env: str) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in blas_threads.USER_COUNTS}
    done = subprocess.run([sys.executable, "-c", PROBE, "libraries" if libraries else "env"], env={**clean, **env},
                          capture_output=True, text=True, check=True, timeout=60)
    return json.loads(done.stdout.splitlines()[-1])


def test_unset_counts_become_one_thread_for_every_openblas_loaded():
    got = _probe(libraries=True)
    assert got["env"]["OPENBLAS_NUM_THREADS"] == "1" and got["env"]["MKL_NUM_THREADS"] == "1"
    assert got["env"]["OMP_NUM_THREADS"] is None  # torch's threads are not the CLI's to set
    assert got["threads"] and all(n == 1 for n in got["threads"])  # numpy's and scipy's libraries


@pytest.mark.parametrize("name", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "GOTO_NUM_THREADS", "MKL_NUM_THREADS"])
def test_a_count_the_user_set_stands(name):
    got = _probe(**{name: "2"})
    assert got["env"] == {k: ("2" if k == name else None) for k in blas_threads.USER_COUNTS}


def test_a_process_with_numpy_loaded_keeps_its_choice(monkeypatch):
    for name in blas_threads.USER_COUNTS:
        monkeypatch.delenv(name, raising=False)
    assert "numpy" in sys.modules  # pytest's plugins and this suite loaded it
    assert blas_threads.one_blas_thread() is False
    assert not any(name in os.environ for name in blas_threads.USER_COUNTS)
