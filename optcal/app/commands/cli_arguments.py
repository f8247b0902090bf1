"""The parser's shared parts: argument types, a subcommand's page, the common flags."""

from __future__ import annotations

import argparse

__all__ = [
    "EXIT_CODES",
    "add_calibration_arguments",
    "add_common",
    "parse_alpha",
    "parse_count",
    "parse_seed",
    "parse_stiffness",
    "parse_sweep",
    "sub_command",
]

EXIT_CODES = """exit codes:
  0  ok
  1  a calibration did not converge (results written, flagged)
  2  bad input: one line on stderr naming the fix; nothing written
  3  unexpected error: one line (--debug for the traceback); please report it"""



def parse_seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return v


def parse_count(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}")
        return v

    return parse


def parse_sweep(text: str) -> tuple[int, int]:
    try:
        lo, hi = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be MIN:MAX poses, e.g. 10:80, got {text!r}") from None
    if not 1 <= lo <= hi:
        raise argparse.ArgumentTypeError(f"MIN:MAX needs 1 <= MIN <= MAX, got {text!r}")
    return lo, hi



def parse_stiffness(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0 [N·m/rad], got {text!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 [N·m/rad], got {text!r}")
    return value



def parse_alpha(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1), got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {text!r}")
    return value



def sub_command(sub, name: str, help: str, description: str, example: str):
    return sub.add_parser(
        name,
        help=help,
        description=description,
        epilog=f"example:\n  {example}\n\n{EXIT_CODES}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_common(p, seed_help: str = "seed (default 0)") -> None:
    p.add_argument("--seed", type=parse_seed, default=0, help=seed_help)
    p.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")


def add_calibration_arguments(p, session_help: str) -> None:
    """The arguments of a command on a finished calibration: its setup, its file, which session."""
    p.add_argument("--setup", required=True, help="setup file (TOML): the calibration's")
    p.add_argument("--calibration", required=True, help="calibration.json (or the folder holding it)")
    p.add_argument("--session", default=None, help=session_help)
