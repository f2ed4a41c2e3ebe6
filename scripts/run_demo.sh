#!/usr/bin/env bash
# Set up the environment and run the main job: the Blender batch demo on the built-in default
# model, writing out/demo.blend and the preview out/demo.png.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_env.sh"
cd "$root"
mkdir -p out
exec .venv/bin/python scripts/batch.py --output out/demo.blend --render out/demo.png "$@"
