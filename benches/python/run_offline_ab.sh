#!/usr/bin/env bash
# Interleaved A/B rounds of the offline-RL updates (CQL, IQL, BC): delayrl
# (benches/benches/offline.rs), then PyTorch (bench_offline_updates.py), ROUNDS times, one thread
# each, the load before each run — the loop of run_delayed_ab.sh with this pair.
#
#     bash benches/python/run_offline_ab.sh [ROUNDS=3] [REPEATS=15] [OUT=target/offline-ab]
#
# PYTHON defaults to target/venv-torch/bin/python (python3 -m venv target/venv-torch;
# target/venv-torch/bin/pip install torch numpy).
set -euo pipefail
cd "$(dirname "$0")"
BENCH=offline SCRIPT=bench_offline_updates.py PYTHON=${PYTHON:-target/venv-torch/bin/python} \
    exec bash run_delayed_ab.sh "$@"
