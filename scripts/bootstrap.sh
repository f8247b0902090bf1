#!/usr/bin/env bash
# Set up (or update) the virtualenv at .venv with optcal and its test tools.
# Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e ".[test,torch]"
# Compile the source tree's bytecode now: an editable install leaves none, and where
# PYTHONDONTWRITEBYTECODE is set (as on CI machines here) Python never writes it, so every
# `optcal` run and test process would compile the modules it imports again (~0.3 s of a score).
# Python checks each .pyc against its source, so an edited module is simply compiled in memory.
.venv/bin/python -m compileall -q -j 0 -x '/benchmarks/out/' optcal planners reports tests scripts benchmarks >/dev/null
