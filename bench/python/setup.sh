#!/usr/bin/env bash
# Creates the Python environment for the peer benchmarks and interop tests:
# PyTorch (CPU use), safetensors, numpy, mcap, MuJoCo, matplotlib. Only benches, peer checks
# and opt-in tests use it;
# no locowm crate depends on Python.
# Usage: bash bench/python/setup.sh [venv dir, default target/pyenv]; prints the python path.
set -euo pipefail
dir=${1:-target/pyenv}
if [ ! -x "$dir/bin/python" ]; then
  python3 -m venv "$dir"
fi
"$dir/bin/python" -m pip install -q --disable-pip-version-check torch safetensors numpy mcap mujoco matplotlib >&2
echo "$dir/bin/python"
