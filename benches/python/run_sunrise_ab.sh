#!/usr/bin/env bash
# Interleaved A/B rounds of the SUNRISE update: delayrl (benches/benches/sunrise.rs), then PyTorch
# (bench_sunrise_update.py), ROUNDS times, one thread each, the load before each run — the loop of
# run_delayed_ab.sh with this pair.
#
#     bash benches/python/run_sunrise_ab.sh [ROUNDS=3] [REPEATS=15] [OUT=target/sunrise-ab]
#
# PYTHON defaults to target/venv-torch/bin/python (python3 -m venv target/venv-torch;
# target/venv-torch/bin/pip install torch numpy).
set -euo pipefail
cd "$(dirname "$0")"
BENCH=sunrise SCRIPT=bench_sunrise_update.py PYTHON=${PYTHON:-target/venv-torch/bin/python} \
    exec bash run_delayed_ab.sh "$@"
