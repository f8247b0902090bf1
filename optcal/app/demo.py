"""``optcal demo``: the whole lab workflow on the built-in default, with a known answer.

AR-601M leg beside an iiwa 14 (the README's setup: hip 0.95 m in front of the
iiwa base, 0.55 m up, leg horizontal toward the arm):
1. plan 30 poses in the shared workspace (certified D-efficiency, baselines);
2. score the plan before the session;
3. simulate the session: a true robot with the paper's Table II offsets and
   base/tool 10 mm / 2° from the nominal, the iiwa's noise;
4. calibrate with ``lm`` and the paper's ``two-step`` from the data alone
   (offset.q1 and offset.q6 held by the datum convention), and with ``lm`` and
   the priors a lab has (trunk frame touched with the iiwa: 0.05 mm / 0.005°;
   the adapter's drawing: 0.1 mm / 0.05°), which determine all six offsets;
5. every fit written to its own folder (``lm/``, ``two_step/``, ``lm_with_datum/``,
   with ``plan/`` and ``score/``), one HTML report holding the plan, the score,
   every fit against the truth and the calibration with the datum; a final
   table of true against estimated offsets, residuals before/after and the time
   per stage.

Each stage runs the job a lab runs (:mod:`optcal.app`: ``plan``, ``simulate``, ``score``,
``calibrate``), so the demo's files are the jobs' own.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from optcal.app import calibrate_job, plan_job, score_job, simulate_job
from optcal.app.output_set import write_output_set
from optcal.app.setup_loading import parse_setup
from optcal.files.units import deg_to_rad, rad_to_deg, transform_to_xyz_rpy
from optcal.kinematics.rigid_motion import frame_error
from optcal.models import PAPER_OFFSETS_DEG, default_setup_raw
from optcal.synthetic.simulation import Truth

__all__ = ["DEMO_SETUP", "PAPER_OFFSETS_DEG", "run_demo"]

DEMO_SETUP = default_setup_raw()  # the built-in default (package data), as a TOML table
DATUM_STD = {"base": ([0.05] * 3, [0.005] * 3), "tool": ([0.1] * 3, [0.05] * 3)}


def _with_datum(raw: dict, truth: Truth, rng) -> dict:
    """The setup as a lab with a measured datum writes it: nominal = truth + datum error."""
    raw = copy.deepcopy(raw)
    for group, T_true in (("base", truth.T_world_base), ("tool", truth.T_foot_tool)):
        std_mm, std_deg = DATUM_STD[group]
        err = frame_error(rng.normal(0, np.array(std_mm) / 1000.0), deg_to_rad(rng.normal(0, std_deg)))
        xyz, rpy = transform_to_xyz_rpy(T_true @ err)
        raw[group] = {
            "xyz_m": xyz.tolist(),
            "rpy_rad": rpy.tolist(),
            "prior_std_xyz_mm": std_mm,
            "prior_std_rot_deg": std_deg,
        }
    return raw


def _offset_cells(result, setup) -> list[str]:
    cells = []
    for j in setup.chain.joint_names:
        i = setup.parameters.index(f"offset.{j}")
        v, sd = rad_to_deg(result.x[i]), result.std[i]
        cells.append(f"{v:+8.4f} ± {rad_to_deg(sd):.4f}" if np.isfinite(sd) else f"{v:+8.4f} (convention)")
    return cells


def _truth(setup) -> Truth:
    """The simulated robot: the paper's Table II offsets, base and tool 10 mm / 2° from the nominal."""
    offsets = deg_to_rad([PAPER_OFFSETS_DEG[j] for j in setup.chain.joint_names])
    return Truth(
        offsets,
        setup.base.T_nominal @ frame_error([0.008, -0.006, 0.0], deg_to_rad([1.2, -1.0, 0.8])),
        setup.tool.T_nominal @ frame_error([0.004, 0.005, -0.006], deg_to_rad([-1.0, 1.2, 1.0])),
    )


def _timed(times: dict, stage: str, job):
    """``job()``, its wall time recorded under ``stage``."""
    t0 = time.perf_counter()
    out = job()
    times[stage] = time.perf_counter() - t0
    return out


def _echo_offsets(echo, setup, fits: dict) -> None:
    """The final table: true against estimated offsets, residuals before and after."""
    lm, two_step, datum = (fit.result for fit in fits.values())
    echo("\n== summary: offsets dq [deg] (t = q + dq) ==")
    cols = (_offset_cells(lm, setup), _offset_cells(two_step, setup), _offset_cells(datum, setup))
    echo(
        f"  {'joint':<6} {'true':>8} {'lm, data alone':>22} {'two-step, data alone':>22} {'lm with datum':>22}"
    )
    for k, j in enumerate(setup.chain.joint_names):
        echo(f"  {j:<6} {PAPER_OFFSETS_DEG[j]:+8.4f} {cols[0][k]:>22} {cols[1][k]:>22} {cols[2][k]:>22}")
    echo("  (from the data alone q1 and q6 cannot be told apart from the base and tool rotations: held at 0;")
    echo(
        "   two-step's sub-steps 'estimate' them anyway — an echo of its start, folded back into the frames)"
    )
    echo(
        f"\n  residual per pose, position mm     before {lm.before.position_mm.mean():9.3f}"
        f"   after lm {lm.after.position_mm.mean():7.3f}   after two-step {two_step.after.position_mm.mean():7.3f}"
    )
    echo(
        f"  residual per pose, orientation deg before {lm.before.orientation_deg.mean():9.4f}"
        f"   after lm {lm.after.orientation_deg.mean():7.4f}   after two-step"
        f" {two_step.after.orientation_deg.mean():7.4f}"
    )
    echo(f"  noise floor (mean norm of a 0.15 mm / axis error) {1.596 * 0.15:.3f} mm")


def _echo_stages(echo, plan, score, fits: dict, truth: Truth) -> None:
    """The jobs' own summaries, stage by stage."""
    echo("== optcal demo: AR-601M leg measured by an iiwa 14 (simulated lab session) ==")
    echo("placement: the README's setup (hip 0.95 m in front of the iiwa base, 0.55 m up, leg horizontal)")
    echo("\n-- 1. plan --")
    echo(plan.summary())
    echo("\n-- 2. score the plan before the session --")
    echo(score.summary())
    echo("\n-- 3. calibrate the simulated session (truth: the paper's Table II offsets) --")
    echo(fits["lm"].summary(truth_offsets_rad=truth.offsets_rad))
    echo("\n-- 4. with the datum a lab has (trunk frame touched with the iiwa: 0.05 mm / 0.005 deg;")
    echo("      the adapter's drawing: 0.1 mm / 0.05 deg) all six offsets are determined --")
    echo(fits["lm_with_datum"].summary(truth_offsets_rad=truth.offsets_rad))


def run_demo(
    out_dir="out/demo", seed: int = 0, n_poses: int = 30, pool_size: int = 10000, echo=print
) -> dict:
    """Run the demo, write its files under ``out_dir`` and return the timings [s].

    Each stage is the job a lab runs (:mod:`optcal.app`): plan, simulate, score, calibrate.
    """
    out = Path(out_dir)
    times: dict[str, float] = {}
    setup = parse_setup(DEMO_SETUP, "<built-in demo setup>")
    plan = _timed(times, "plan", lambda: plan_job.plan(setup, n_poses, pool=pool_size, seed=seed, sweep=(12, 60)))

    from optcal.reports.demo_report import DemoFigures, render_demo_report

    figures = DemoFigures()  # each part's figures drawn from the moment its result is known
    try:
        figures.add_plan(plan.planned)  # drawn while the demo simulates, scores and calibrates
        truth = _truth(setup)
        simulation = _timed(times, "simulate", lambda: simulate_job.simulate(setup, plan, truth=truth, seed=seed))
        # the planner's own pool; the optimised plan of the same size is the plan's own selection (remembered:
        # design_memo.py), so comparing with it costs nothing here
        score = _timed(
            times, "score the plan", lambda: score_job.score(setup, plan, pool=pool_size, seed=seed, compare_plan=True)
        )
        figures.add_score(score)
        fits = {
            "lm": _timed(times, "calibrate lm (data alone)", lambda: calibrate_job.calibrate(setup, simulation)),
            "two_step": _timed(
                times, "calibrate two-step", lambda: calibrate_job.calibrate(setup, simulation, method="two-step")
            ),
        }
        t0 = time.perf_counter()
        setup_datum = parse_setup(_with_datum(DEMO_SETUP, truth, np.random.default_rng(seed + 1)), "<demo + datum>")
        fits["lm_with_datum"] = calibrate_job.calibrate(setup_datum, simulation)
        times["calibrate lm (with datum)"] = time.perf_counter() - t0

        labelled = dict(zip(("lm, data alone", "two-step, data alone", "lm with datum"), fits.values(), strict=True))
        report = _timed(
            times,
            "report",
            lambda: render_demo_report(
                plan.planned,
                score,
                {k: f.result for k, f in labelled.items()},
                dict(PAPER_OFFSETS_DEG),
                "lm with datum",
                figures=figures,
            ),
        )
    finally:
        figures.close()  # a stage failed: the figures started are given up
    # every fit in its own folder; the plan and the score in theirs; one report for all
    files = {f"plan/{name}": text for name, text in plan.files().items()}
    files.update({f"score/{name}": text for name, text in score.files().items()})
    files.update(simulation.files())
    for folder, fit in fits.items():
        files.update({f"{folder}/{name}": text for name, text in fit.files().items()})
    files.update(report.files())
    write_output_set(out, files)

    _echo_stages(echo, plan, score, fits, truth)
    _echo_offsets(echo, setup, fits)
    echo("\n-- time per stage --")
    for k, v in times.items():
        echo(f"  {k:<28} {v:7.2f} s")
    echo(f"  {'total':<28} {sum(times.values()):7.2f} s")
    folders = sorted({n.split("/")[0] + "/" for n in files if "/" in n and not n.startswith("figures/")})
    echo(f"\nfiles in {out}: report.html (plan, score, every fit against the truth, the calibration), "
         f"measurements.csv, {', '.join(folders)} figures/")
    return times
