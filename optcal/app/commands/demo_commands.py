"""The commands on the built-in models: ``demo`` (the whole workflow), ``models``.

Each command: ``add_<command>(sub)`` defines its arguments, ``_cmd_<command>(args)`` runs its job
(imported on call, so ``--help`` loads no job).
"""

from __future__ import annotations

from optcal.app.commands.cli_arguments import add_common, sub_command

__all__ = ["add_demo", "add_models"]


def _cmd_demo(args) -> int:
    from optcal.app.demo import run_demo

    run_demo(args.out, seed=args.seed)
    return 0


def _cmd_models(args) -> int:
    from optcal.models import MODELS

    for entry in MODELS.values():
        print(f"{entry.name:<12} {entry.description}")
    return 0


def add_demo(sub) -> None:
    """``optcal demo``: its arguments."""
    p = sub_command(
        sub,
        "demo",
        "plan, simulate and calibrate the built-in AR-601M + iiwa default",
        "The whole lab workflow on the built-in default with a known answer: plan 30 poses, score them, "
        "simulate a session with the paper's Table II offsets, calibrate (lm, two-step, with a datum), report.",
        "optcal demo --out out/demo",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    add_common(p, "noise seed (default 0)")
    p.set_defaults(func=_cmd_demo)


def add_models(sub) -> None:
    """``optcal models``: its arguments."""
    p = sub_command(sub, "models", "list the built-in robot models", "List the built-in robot models.", "optcal models")
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    p.set_defaults(func=_cmd_models)
