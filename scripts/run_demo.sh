#!/usr/bin/env bash
# Set up the environment and run the main job: the Blender batch demo on the built-in pair of
# prisms (a triangular one with a valence-3 and a pentagonal one with a valence-5 singular curve
# along its axis), writing out/demo.blend and the preview out/demo.png (docs/figures/demo.png).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_env.sh"
cd "$root"
mkdir -p out
# the add-on comes from this checkout (scripts/batch.py explains how it finds one)
PYTHONPATH="$root" exec .venv/bin/python scripts/batch.py --model prisms --tet-size 0.04 --resolution 960 720 \
    --output out/demo.blend --render out/demo.png "$@"
