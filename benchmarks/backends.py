"""Throughput of the kinematics backends, with their baselines measured in the same run.

Prints, for the AR-601M leg (6 joints) and the iiwa 14 (7 joints, N up to 1e5):
- configurations per second for FK and for the LOCAL tip Jacobian at
  N = 1e3, 1e4, 1e5, 1e6, for the pinocchio per-pose loop (up to 1e4 only:
  "—" beyond, nothing extrapolated), optcal numpy, optcal torch
  (:class:`optcal.kinematics.torch_kinematics.TorchChain`, float64) and
  pytorch-kinematics as is (its URDF loader, float64, ``jacobian`` turned
  into the tip's axes), on CUDA too where present;
- the peak memory of each: tracemalloc (numpy, pinocchio), growth of the
  process's peak RSS (CPU torch; see :class:`_RssGrowth` for why not
  getrusage alone) and ``torch.cuda.max_memory_allocated`` (GPU). Each
  backend runs in a fresh process, N rising;
- the stacked identification Jacobian (``IdentificationProblem.pose_jacobians``,
  18 parameters) on the leg at 1e5 poses, backend numpy vs torch;
- closed-form reachability of 1e4 iiwa targets, numpy vs torch.
Target (issue "Batched torch backend"): >= 1e6 tip Jacobians/s for the leg on
this 2-core CPU with the fastest backend. Timings are the best of a few runs;
the load average is printed because other processes share the cores: with
another process busy, torch's second OpenMP thread can cost milliseconds per
operation, so a row with the process limited to one thread
(``OMP_NUM_THREADS=1``, set by this script for that worker only) is shown too.

Run: ``.venv/bin/python benchmarks/backends.py`` (about 3 minutes; more on a loaded machine).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optcal.kinematics.chain import load_registered_chain  # noqa: E402

SIZES = (10**3, 10**4, 10**5, 10**6)
PINOCCHIO_MAX = 10**4
CHAINS = {"ar601m-leg": 10**6, "iiwa14": 10**5}  # largest N per chain (keeps the run near 3 minutes)
TARGET_JACOBIANS_PER_S = 1e6
LABELS = {
    "pinocchio": "pinocchio loop",
    "numpy": "optcal numpy",
    "torch": "optcal torch",
    "torch-1t": "optcal torch, 1 thread",
    "pk": "pytorch-kinematics",
    "torch-cuda": "optcal torch (cuda)",
    "pk-cuda": "pytorch-kinematics (cuda)",
}


def _repeats(n: int) -> int:
    return {10**3: 20, 10**4: 10, 10**5: 5}.get(n, 1)


def _best(fn, repeat: int, sync=None) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        if sync:
            sync()
        best = min(best, time.perf_counter() - t)
    return best


def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


class _RssGrowth:
    """Growth [bytes] of the process's peak RSS over a block.

    ``resource.getrusage(...).ru_maxrss`` of a child process starts at its
    parent's peak (inherited at exec), which hides the child's own growth;
    so the kernel's high-water mark is reset (``/proc/self/clear_refs``)
    and read back (``VmHWM``) where Linux allows, getrusage elsewhere.
    """

    def __enter__(self):
        try:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
            self.proc = _status_kib("VmHWM") is not None
        except OSError:
            self.proc = False
        self.before = (
            _status_kib("VmRSS") if self.proc else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        )
        return self

    def __exit__(self, *exc):
        peak = _status_kib("VmHWM") if self.proc else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        self.bytes = max(peak - self.before, 0) * 1024


def worker(backend: str, chain_name: str) -> dict:
    """One row pair: FK and Jacobian rates [configs/s] and peak memory [bytes] of a backend at every N."""
    chain = load_registered_chain(chain_name)
    top = PINOCCHIO_MAX if backend == "pinocchio" else CHAINS[chain_name]
    sizes = [n for n in SIZES if n <= top]
    out = {}
    if backend in ("numpy", "pinocchio"):
        from optcal.kinematics.forward_kinematics import fk, fk_jacobian

        def calls(t):
            return {"fk": lambda: fk(chain, t, backend), "jac": lambda: fk_jacobian(chain, t, backend)}
    else:
        import torch

        from optcal.kinematics.torch_kinematics import TorchChain
        from tests.pk_compare import pk_chain, pk_fk, pk_fk_jacobian

        device = "cuda" if backend.endswith("-cuda") else "cpu"
        sync = torch.cuda.synchronize if device == "cuda" else None
        if backend.startswith("pk"):
            serial = pk_chain(chain, torch.float64, device, exact_origins=False)  # the loader's chain as is

            def calls(t):
                tt = torch.from_numpy(t).to(device)
                return {"fk": lambda: pk_fk(serial, tt), "jac": lambda: pk_fk_jacobian(serial, tt)}
        else:
            tc = TorchChain.from_chain(chain, torch.float64, device)

            def calls(t):
                tt = torch.from_numpy(t).to(device)
                return {"fk": lambda: tc.fk(tt), "jac": lambda: tc.fk_jacobian(tt)}

    rng = np.random.default_rng(0)
    for i, n in enumerate(sizes):
        t = rng.uniform(chain.lower_rad, chain.upper_rad, size=(n, chain.n_joints))
        for kind, fn in calls(t).items():
            if backend in ("numpy", "pinocchio"):
                if i == 0:
                    fn()  # warm-up
                rate = n / _best(fn, _repeats(n))
                tracemalloc.start()
                fn()
                mem = tracemalloc.get_traced_memory()[1]
                tracemalloc.stop()
            else:
                with torch.inference_mode():
                    if i == 0:
                        fn()  # warm-up (lazy initialisation, CUDA kernels)
                    if device == "cuda":
                        torch.cuda.synchronize()
                        torch.cuda.reset_peak_memory_stats()
                    with _RssGrowth() as rss:
                        rate = n / _best(fn, _repeats(n), sync)
                    mem = torch.cuda.max_memory_allocated() if device == "cuda" else rss.bytes
            out[f"{kind} {n}"] = (rate, mem)
    return out


def _row(backend: str, chain_name: str) -> dict:
    env = dict(os.environ)
    if backend == "torch-1t":  # the process's own setting: the library leaves torch's threads alone
        env["OMP_NUM_THREADS"] = "1"
    run = subprocess.run(
        [sys.executable, __file__, "--worker", backend.removesuffix("-1t"), chain_name],
        capture_output=True,
        text=True,
        timeout=400,
        check=False,
        env=env,
    )
    if run.returncode != 0:
        print(f"  ({LABELS[backend]} failed: {run.stderr.strip().splitlines()[-1:]})")
        return {}
    return json.loads(run.stdout.strip().splitlines()[-1])


def _fmt_rate(x: float | None) -> str:
    return "—" if x is None else f"{x:.2e}"


def _fmt_mem(b: float | None) -> str:
    if b is None:
        return "—"
    return f"{b / 2**20:.0f} MB" if b >= 2**20 else f"{b / 2**10:.0f} kB"


def _table(chain_name: str, backends: list[str]) -> dict:
    rows = {backend: _row(backend, chain_name) for backend in backends}
    head = f"  {'backend':<27}" + "".join(f"{f'N=1e{round(np.log10(n))}':>21}" for n in SIZES)
    for kind, title in (("fk", "FK"), ("jac", "tip Jacobian")):
        print(f"-- {title}: configs/s (peak memory) --")
        print(head)
        for backend in backends:
            cells = []
            for n in SIZES:
                r = rows[backend].get(f"{kind} {n}")
                cells.append("—" if r is None else f"{_fmt_rate(r[0])} ({_fmt_mem(r[1])})")
            print(f"  {LABELS[backend]:<27}" + "".join(f"{c:>21}" for c in cells))
    return rows


def identification_jacobian(n: int = 10**5) -> None:
    """Stacked identification Jacobian throughput, backend numpy vs torch, on the leg."""
    from optcal.models import default_setup_raw

    DEMO_SETUP = default_setup_raw()

    import optcal.identification.identification_problem as idp
    import optcal.kinematics.forward_kinematics as fkm
    from optcal.files.pose_set import PoseSet
    from optcal.files.setup_file import setup_from_tables
    from optcal.identification.problem_from_setup import build_problem

    setup = setup_from_tables(DEMO_SETUP)
    chain = setup.chain
    q = np.random.default_rng(1).uniform(chain.lower_rad, chain.upper_rad, size=(n, chain.n_joints))
    poses = PoseSet(chain.joint_names, q)
    wired = "torch" in fkm.BACKENDS
    original = idp.fk_jacobian
    if not wired:
        from optcal.kinematics.torch_kinematics import fk_jacobian_torch

        def dispatching(chain, t_rad, backend="numpy"):
            return fk_jacobian_torch(chain, t_rad) if backend == "torch" else original(chain, t_rad, backend)

        idp.fk_jacobian = dispatching  # the benchmark's local stand-in for the dispatch
    try:
        rates, parts = {}, {}
        for backend in ("numpy", "torch"):
            problem = build_problem(setup, poses, backend=backend)
            x = problem.zero()
            rates[backend] = n / _best(lambda p=problem, x=x: p.pose_jacobians(x), 3)
            t = problem.joint_angles(x)
            parts[backend] = n / _best(lambda b=backend, t=t: idp.fk_jacobian(chain, t, b), 3)
    finally:
        idp.fk_jacobian = original
    how = (
        "dispatch in optcal.kinematics.forward_kinematics"
        if wired
        else "NOT wired yet: measured through a local monkeypatch"
    )
    print(
        f"== stacked identification Jacobian (18 parameters), leg, {n:.0e} poses; backend='torch': {how} =="
    )
    for backend in ("numpy", "torch"):
        print(
            f"  backend {backend:<6}: pose_jacobians {rates[backend]:9.3g} poses/s"
            f"   (its tip Jacobians alone {parts[backend]:9.3g} poses/s)"
        )
    print(f"  speed-up x{rates['torch'] / rates['numpy']:.1f} (the rest of pose_jacobians is numpy)")


def reachability_throughput(n: int = 10**4) -> None:
    """Closed-form reachability of iiwa flange targets: the numpy version vs the torch one."""
    import torch

    from optcal.kinematics.forward_kinematics import fk
    from optcal.planners.reachability.elbow_sweep import reachability
    from optcal.planners.reachability.spherical_arm_ik import SphericalArm
    from optcal.planners.reachability.torch_reachability import reachability_torch

    chain = load_registered_chain("iiwa14")
    arm = SphericalArm.from_chain(chain)
    rng = np.random.default_rng(2)
    T = fk(chain, rng.uniform(-np.pi, np.pi, (n, 7)))
    T[: n // 5, :3, 3] *= 1.5  # a fifth out of reach
    lo, hi = chain.lower_rad, chain.upper_rad
    runs = {"numpy (its threads)": lambda: reachability(arm, T, lo, hi)}
    runs["torch cpu"] = lambda: reachability_torch(arm, T, lo, hi)
    if torch.cuda.is_available():
        runs["torch cuda"] = lambda: reachability_torch(arm, T, lo, hi, device="cuda")
    print(f"== closed-form reachability, iiwa14, {n:.0e} targets, 72 elbow angles x 8 branches ==")
    ok = None
    for name, fn in runs.items():
        result = fn()
        same = "" if ok is None else f"   ok flags {'equal' if np.array_equal(result.ok, ok) else 'DIFFER'}"
        ok = result.ok if ok is None else ok
        print(f"  {name:<20} {n / _best(fn, 3):9.3g} targets/s{same}")


def main() -> None:
    import torch

    start = time.perf_counter()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} intra-op threads, "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}; "
        f"CUDA: {torch.cuda.get_device_name() if torch.cuda.is_available() else 'none'}"
    )
    backends = ["pinocchio", "numpy", "torch", "torch-1t", "pk"]
    if torch.cuda.is_available():
        backends += ["torch-cuda", "pk-cuda"]
    best = {}
    for chain_name in CHAINS:
        n_joints = load_registered_chain(chain_name).n_joints
        print(f"== {chain_name} ({n_joints} joints), float64 ==")
        results = _table(chain_name, backends)
        best[chain_name] = max(
            ((r[0], b, k) for b, row in results.items() for k, r in row.items() if k.startswith("jac")),
            default=(0.0, "none", ""),
        )
    identification_jacobian()
    reachability_throughput()
    rate, backend, cell = best["ar601m-leg"]
    verdict = "met" if rate >= TARGET_JACOBIANS_PER_S else "NOT met"
    n = int(cell.split()[1]) if cell else 0
    print(
        f"target >= {TARGET_JACOBIANS_PER_S:.0e} leg tip Jacobians/s: {verdict} "
        f"(best: {LABELS.get(backend, backend)}, {rate:.2e}/s at N = {n:.0e})"
    )
    print(f"load average at the end {os.getloadavg()[0]:.1f}; total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--worker":
        print(json.dumps(worker(sys.argv[2], sys.argv[3])))
    else:
        main()
