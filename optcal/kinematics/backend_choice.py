"""Which kinematics backend is fastest for a batch of poses: each one's measured cost, torch's import included.

The planner's information blocks of ``n`` poses (the pool's ``design_information``)
cost, measured by ``benchmarks/plan_backend.py`` on a 2-core CPU with one BLAS
thread (issue 28): numpy 1.4e-5 s per pose; torch on the CPU 1.1e-5 s per pose once
imported, but importing torch and pytorch_kinematics takes about 3 s (8 s under load). Beyond the kinematics (a tenth of numpy's per-pose cost
since its Jacobian lost its einsum) the blocks' algebra is numpy's whatever the
backend, so a GPU can save at most that tenth: the model charges torch on a GPU
numpy's cost less the kinematics (a bound: no GPU here to measure it on).

A backend other than numpy is chosen only where the model saves more than
:data:`MIN_SAVING_S` (its numbers differ from numpy's in the last digits, 1e-10): in
practice never in a fresh command-line process (torch not yet imported) below a few
million poses.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

__all__ = ["MIN_SAVING_S", "backend_seconds", "cuda_device_visible", "fastest_backend"]

NUMPY_S_PER_POSE = 1.4e-5
TORCH_CPU_S_PER_POSE = 1.1e-5
KINEMATICS_SHARE = 0.1  # of numpy's per-pose cost: what a GPU takes over
TORCH_IMPORT_S = 3.0
MIN_SAVING_S = 0.5


def cuda_device_visible() -> bool:
    """Whether an NVIDIA GPU is visible to this process, read from the driver (never imports torch)."""
    gpus = Path("/proc/driver/nvidia/gpus")
    try:
        return gpus.is_dir() and any(gpus.iterdir())
    except OSError:
        return False


def backend_seconds(n_poses: int) -> dict[str, float]:
    """The modelled seconds [s] of the information blocks of ``n_poses`` poses per available backend.

    torch's entry includes its import unless this process has imported it already.
    """
    costs = {"numpy": n_poses * NUMPY_S_PER_POSE}
    if "torch" in sys.modules or importlib.util.find_spec("torch") is not None:
        per_pose = NUMPY_S_PER_POSE * (1.0 - KINEMATICS_SHARE) if cuda_device_visible() else TORCH_CPU_S_PER_POSE
        costs["torch"] = (0.0 if "torch" in sys.modules else TORCH_IMPORT_S) + n_poses * per_pose
    return costs


def fastest_backend(n_poses: int) -> str:
    """The backend of least modelled cost for ``n_poses`` configurations (never imports torch):
    numpy unless another saves more than :data:`MIN_SAVING_S`."""
    costs = backend_seconds(n_poses)
    best = min(costs, key=costs.__getitem__)
    return best if costs["numpy"] - costs[best] > MIN_SAVING_S else "numpy"
