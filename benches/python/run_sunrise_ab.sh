#!/usr/bin/env bash
# Interleaved A/B rounds of the SUNRISE update benchmarks: delayrl (benches/benches/sunrise.rs), then
# PyTorch (bench_sunrise_update.py), ROUNDS times, one thread each, the load before each run.
#
#     bash benches/python/run_sunrise_ab.sh [ROUNDS=3] [REPEATS=15] [OUT=target/sunrise-ab]
#
# PYTHON defaults to target/venv-torch/bin/python (python3 -m venv target/venv-torch;
# target/venv-torch/bin/pip install torch numpy).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS=${1:-3}
REPEATS=${2:-15}
OUT=${3:-target/sunrise-ab}
PYTHON=${PYTHON:-target/venv-torch/bin/python}
mkdir -p "$OUT"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 RAYON_NUM_THREADS=1
cargo bench -p delayrl-benches --bench sunrise --no-run 2>/dev/null
BIN=$(cargo bench -p delayrl-benches --bench sunrise --no-run --message-format=json 2>/dev/null |
    "$PYTHON" -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "sunrise" and m.get("executable"):
        print(m["executable"])')
grep -m1 "model name" /proc/cpuinfo | tee "$OUT/cpu.txt"
for r in $(seq 1 "$ROUNDS"); do
    echo "round $r ours   $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
    "$BIN" --repeats "$REPEATS" > "$OUT/ours_$r.jsonl"
    echo "round $r theirs $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
    "$PYTHON" benches/python/bench_sunrise_update.py --repeats "$REPEATS" > "$OUT/theirs_$r.jsonl"
done
echo "round end       $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
