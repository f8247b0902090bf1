"""Load a setup with every table checked: the core's and those the planner owns.

The core (:func:`optcal.files.setup_file.read_setup_file`, :func:`~optcal.files.setup_file.setup_from_tables`) reads the robots, frames,
priors and noise and keeps the planner's tables as written; this loader also
runs the planner's checks (:func:`optcal.planners.plan.plan_settings.plan_settings`, the ``[session]`` table's
:func:`optcal.planners.session.session_settings.parse_session`) and the ``[recording]`` table's
(:func:`optcal.recording.recording_settings.recording_settings`), so
a mistake anywhere in the file is reported before any work, by every command.
"""

from __future__ import annotations

from optcal.files.setup_file import Setup, read_setup_file, setup_from_tables

__all__ = ["check_setup", "load_setup", "parse_setup"]


def check_setup(setup: Setup) -> Setup:
    """Run the planner's checks of ``setup``'s tables; returns ``setup``."""
    from optcal.planners.plan.plan_settings import plan_settings
    from optcal.planners.session.session_settings import parse_session
    from optcal.recording.recording_settings import recording_settings

    plan_settings(setup)
    if "recording" in setup.raw:
        recording_settings(setup)
    if setup.measurer is not None and "session" in setup.raw:
        parse_session(setup.raw.get("session"), setup.chain, setup.measurer, setup.path)
    return setup


def load_setup(path) -> Setup:
    """Read a setup file (TOML) and check every table of it."""
    return check_setup(read_setup_file(path))


def parse_setup(raw: dict, path: str = "<string>", base_dir=None) -> Setup:
    """Build a :class:`Setup` from a parsed TOML table and check every table of it."""
    return check_setup(setup_from_tables(raw, path, base_dir))
