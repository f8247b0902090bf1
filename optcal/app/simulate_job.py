"""The ``simulate`` job: synthetic measurements of a pose list on a known robot, written as calibrate reads them.

::

    import optcal
    sim = optcal.simulate("examples/setup.toml", "examples/plan.csv", truth="examples/truth.toml", seed=1)
    sim.write("out/measurements.csv")
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from optcal.app.job_inputs import as_poses, as_setup
from optcal.app.output_set import write_output_set
from optcal.errors import OutputError
from optcal.files.measurement_file import measurements_text
from optcal.files.pose_set import PoseSet
from optcal.files.setup_file import Setup
from optcal.synthetic.simulation import Truth, load_truth, simulate_measurements

__all__ = ["Simulation", "simulate"]


@dataclass(frozen=True)
class Simulation:
    """The ``simulate`` job's result: synthetic measurements of a pose list on a known robot.

    Attributes:
        measurements: the measured poses; truth: the robot they were measured on; seed: the noise's.
    """

    measurements: PoseSet
    truth: Truth
    seed: int
    inputs: tuple[str, ...] = ()
    setup: Setup | None = None

    def files(self, name: str = "measurements.csv") -> dict:
        """The measurement file, in the setup's ``[measurements]`` format (as calibrate reads it)."""
        s = self.setup
        fmt, prismatic = (None, None) if s is None else (s.measurements, s.chain.prismatic)
        carry = () if s is None or s.measurer is None else tuple(n.lower() for n in s.measurer.joint_names)
        return {name: measurements_text(self.measurements, fmt, prismatic, carry)}

    def write(self, path) -> Path:
        """Write the measurement file ``path`` (a file, as ``optcal simulate --out`` takes; nothing else
        in its folder is touched)."""
        path = Path(path)
        if path.is_dir():
            raise OutputError(f"{path}: is a folder; give the measurement file to write, e.g. {path}/measurements.csv")
        (written,) = write_output_set(path.parent, self.files(path.name), self.inputs, owned=False)
        return written


def simulate(setup, poses, *, truth, seed: int = 0, position_only: bool = False) -> Simulation:
    """Synthetic measurements of ``poses`` (a pose list, :class:`PoseSet` or :class:`~optcal.app.plan_job.Plan`) on ``truth``
    (the pose list's measurer joints, ``a1..a7``, are kept in the file, as a filled template has them).

    ``truth``: a truth file (TOML) or a :class:`~optcal.synthetic.simulation.Truth`.
    """
    setup = as_setup(setup)
    pose_set = as_poses(poses, setup)
    sources = (setup.path, pose_set.source) + (() if isinstance(truth, Truth) else (str(truth),))
    truth = truth if isinstance(truth, Truth) else load_truth(truth, setup)
    measured = simulate_measurements(setup, pose_set, truth, seed=seed, orientation=not position_only)
    return Simulation(measured, truth, seed, sources, setup)
