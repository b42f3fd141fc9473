#!/usr/bin/env bash
# The speed figures a GPU gives (issue 23), in one command, on a machine where `offer` is
# installed with a CUDA build of JAX (pip install -e '.[test]' "jax[cuda12]"):
#   bash benchmarks/gpu.sh [OUT]
# writes OUT/bench.json (offer bench: mountain car at 48, 256 and 4,096 runs, every algorithm
# at 48 runs, the helicopter at 4,096 runs) and OUT/reproduce/ (the whole offer reproduce,
# each panel's wall time in its report), and prints both tables. OUT defaults to gpu-results.
set -euo pipefail
out="${1:-gpu-results}"
mkdir -p "$out"
python -c "import jax; print('devices:', jax.devices())"
offer bench --runs 48,256,4096 --helicopter-runs 4096 --out "$out/bench.json"
offer reproduce --out "$out/reproduce"
