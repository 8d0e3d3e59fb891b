#!/usr/bin/env bash
# Run a delayrl reproduction on a Slurm cluster as a job array of shards, then merge.
#
#   NAME=adrl-mujoco DIR=/shared/delayrl/adrl-mujoco scripts/slurm_grid.sh
#   NAME=adrl-acrobot DIR=/shared/runs/acrobot FLAGS="--quick --seeds 3" SHARDS=8 \
#       DELAYRL=/shared/bin/delayrl scripts/slurm_grid.sh
#
# Run with bash on a login node, this script submits itself once per phase of the grid
# (sbatch), then the merge:
#
#   phase k  an array of SHARDS tasks (the #SBATCH --array below, or SHARDS): task i runs
#            `delayrl reproduce NAME --phase k --shard i/SHARDS --out DIR`, i.e. the cells of
#            phase k whose index is i mod SHARDS, in parallel on its CPUs. Phase k starts
#            once every phase k−1 task has ended (afterany): phase 0 holds the cells that
#            read no other cell, phase 1 those that read phase 0 (DIDA's expert; DFBT's
#            datasets from the expert runs), and so on (DFBT: runs → datasets → mixed
#            dataset → beliefs → learners). A cell whose input is not finished (a task of
#            the phase before failed or timed out) is refused rather than read half-done;
#   final    the last phase runs again after it (afterany), so cells of tasks that failed,
#            timed out or were preempted resume from their last checkpoint; finished cells
#            are skipped;
#   merge    one job after the final pass succeeded (afterok): `delayrl merge DIR --out DIR`
#            writes DIR/table.md, table.json and report.html, the bytes a single-process
#            `delayrl reproduce NAME --out DIR` writes.
#
# If a pass or the merge fails, fix the cause and run this script again with the same
# settings: finished cells are never rerun.
#
# Settings (environment variables; sbatch passes the environment on to the jobs):
#   NAME     the reproduction (delayrl reproduce --help)                   required
#   DIR      the grid's folder, on a file system every node mounts         required
#   FLAGS    grid options, the same for every pass: "--quick", "--seeds N"  default none
#   SHARDS   array size; the array must be 0..SHARDS-1 (no step)           default 16
#   DELAYRL  the binary, at the same path on every node                    default delayrl
# Per-task resources are the #SBATCH lines below (or sbatch options in SBATCH_* variables);
# a task runs --jobs $SLURM_CPUS_PER_TASK cells at a time, each single-threaded.
#
# Untested here (no Slurm on the development machine); the delayrl side of it — shards,
# skip/resume, refusing unfinished inputs, merge — is tested in rl/tests/reproduce.rs.

#SBATCH --job-name=delayrl-grid
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=2G
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --output=slurm-%x-%A_%a.out

set -euo pipefail

: "${NAME:?set NAME, e.g. NAME=adrl-mujoco}"
: "${DIR:?set DIR, the grid folder on a shared file system}"
FLAGS=${FLAGS:-}
SHARDS=${SHARDS:-16}
DELAYRL=${DELAYRL:-delayrl}
# shellcheck disable=SC2206  # FLAGS is a list of words on purpose
flags=($FLAGS)

if [[ -z "${SLURM_JOB_ID:-}" ]]; then
    # ---- on the login node: submit pass 1, pass 2 and the merge
    command -v sbatch >/dev/null || { echo "slurm_grid.sh: no sbatch here" >&2; exit 2; }
    # check the arguments once, before anything is queued (prints nothing on success)
    "$DELAYRL" reproduce "$NAME" "${flags[@]}" --list-cells >/dev/null
    mkdir -p "$DIR"
    # the highest phase of the grid's cells (--list-cells prints one JSON object per cell)
    phases=$("$DELAYRL" reproduce "$NAME" "${flags[@]}" --list-cells |
        grep -o '"phase":[0-9]*' | cut -d: -f2 | sort -n | tail -1)
    script=$(readlink -f "$0")
    array="--array=0-$((SHARDS - 1))"
    after=()
    ids=()
    for phase in $(seq 0 "$phases") "$phases"; do
        id=$(sbatch --parsable "$array" --export=ALL,PHASE="$phase" "${after[@]}" "$script")
        after=(--dependency="afterany:${id%%;*}")
        ids+=("phase $phase: ${id%%;*}")
    done
    merge=$(sbatch --parsable --job-name=delayrl-merge --cpus-per-task=1 --time=01:00:00 \
        --output="slurm-delayrl-merge-%j.out" --dependency="afterok:${id%%;*}" \
        --wrap="$(printf '%q ' "$DELAYRL" merge "$DIR" --out "$DIR")")
    echo "submitted: ${ids[*]} (the last twice: the final pass); merge ${merge}; the table: $DIR/table.md"
    exit 0
fi

# ---- inside an array task: one shard of one phase
shard="${SLURM_ARRAY_TASK_ID:?run as a job array}/${SLURM_ARRAY_TASK_COUNT:?}"
cmd=("$DELAYRL" reproduce "$NAME" "${flags[@]}" --phase "${PHASE:?}" --shard "$shard"
     --out "$DIR" --jobs "${SLURM_CPUS_PER_TASK:-1}" --quiet)
echo "phase $PHASE, shard $shard on $(hostname): ${cmd[*]}"
"${cmd[@]}"
