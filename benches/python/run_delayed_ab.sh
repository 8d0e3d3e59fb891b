#!/usr/bin/env bash
# Interleaved A/B rounds of the delayed-RL benchmarks: delayrl (benches/benches/delayed.rs), then
# PyTorch/NumPy (bench_delayed_updates.py), ROUNDS times, one thread each, the load before each run.
#
#     bash benches/python/run_delayed_ab.sh [ROUNDS=3] [REPEATS=15] [OUT=target/delayed-ab]
#
# PYTHON defaults to target/venv-bench/bin/python (python3 -m venv target/venv-bench;
# target/venv-bench/bin/pip install torch numpy threadpoolctl).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS=${1:-3}
REPEATS=${2:-15}
# the pair to interleave: our bench target and its PyTorch script (run_sunrise_ab.sh sets both)
BENCH=${BENCH:-delayed}
SCRIPT=${SCRIPT:-bench_delayed_updates.py}
OUT=${3:-target/$BENCH-ab}
PYTHON=${PYTHON:-target/venv-bench/bin/python}
mkdir -p "$OUT"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 RAYON_NUM_THREADS=1
cargo bench -p delayrl-benches --bench "$BENCH" --no-run 2>/dev/null
BIN=$(cargo bench -p delayrl-benches --bench "$BENCH" --no-run --message-format=json 2>/dev/null |
    BENCH="$BENCH" "$PYTHON" -c 'import json,os,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == os.environ["BENCH"] and m.get("executable"):
        print(m["executable"])')
grep -m1 "model name" /proc/cpuinfo | tee "$OUT/cpu.txt"
for r in $(seq 1 "$ROUNDS"); do
    echo "round $r ours   $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
    "$BIN" --repeats "$REPEATS" > "$OUT/ours_$r.jsonl"
    echo "round $r theirs $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
    "$PYTHON" "benches/python/$SCRIPT" --repeats "$REPEATS" > "$OUT/theirs_$r.jsonl"
done
echo "round end       $(date -u +%FT%TZ) $(uptime)" | tee -a "$OUT/load.txt"
