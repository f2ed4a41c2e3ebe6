#!/usr/bin/env bash
# Create (or update) the project's virtual environment in .venv with every pinned dependency and
# solver_lib installed in editable mode from this checkout (so scripts import it without path edits).
# Idempotent: re-running only installs what is missing.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python_bin="${PYTHON:-python3.11}"
command -v "$python_bin" >/dev/null 2>&1 || python_bin=python3
if ! "$python_bin" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "FrameField needs Python 3.11 (bpy 5.0.1 is built only for it); found $("$python_bin" --version 2>&1)" >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  "$python_bin" -m venv .venv
fi
stamp=.venv/.framefield-requirements
want="$(cat requirements.txt requirements-cli.txt requirements-dev.txt requirements-lock.txt | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  # --no-compile: Python compiles modules on first import instead of all of them at install time
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-compile \
    -r requirements-dev.txt -c requirements-lock.txt
  echo "$want" > "$stamp"
fi
# Editable install of solver_lib (pyproject.toml), unless .venv already imports it from this checkout.
# The build backend is pinned in pyproject.toml.
if [ "$(cd / && "$root/.venv/bin/python" -c 'import solver_lib, os; print(os.path.dirname(os.path.dirname(os.path.realpath(solver_lib.__file__))))' 2>/dev/null)" != "$(realpath "$root")" ]; then
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
fi
