#!/usr/bin/env python3
"""Run a delayrl reproduction's cells as Ray tasks, then merge them into its table.

    python scripts/ray_grid.py NAME --out DIR [--quick] [--seeds N]
                               [--table T] [--protocol P]
                               [--address ADDR] [--delayrl PATH] [--cpus-per-cell C]
                               [--retries R]

    # e.g. on a cluster started with `ray start --head` (and `ray start --address=…` on
    # the other nodes), DIR on a file system every node mounts:
    python scripts/ray_grid.py adrl-mujoco --out /shared/delayrl/adrl-mujoco \\
        --address auto --delayrl /shared/delayrl/bin/delayrl

What it does (rl-design.md, "Reproductions are grids of cells"):

1. `delayrl reproduce NAME --list-cells [--quick] [--seeds N]` lists the cells (JSON lines
   with stable ids and a phase);
2. one Ray task per cell runs `delayrl reproduce NAME --cell ID --out DIR [--quick]
   [--seeds N] --quiet --jobs 1` on whichever node Ray picks; the cells of phase 1 (those
   that read another cell's folder, e.g. DIDA's expert) are submitted only after every
   phase-0 task finished;
3. `delayrl merge DIR --out DIR` writes DIR/table.md, table.json and report.html: the same
   bytes as a single-process `delayrl reproduce NAME --out DIR`.

A task that fails or whose node is preempted is retried (--retries): that is harmless, since
a cell resumes from its last checkpoint and a finished cell is skipped. Rerunning this
script after a failure (same NAME, options and --out) finishes what is missing.

Requirements: Ray in the driver's Python (`pip install "ray[default]"`, or just `ray`),
the delayrl binary at the same path on every node (--delayrl, default: `delayrl` on PATH,
else target/release/delayrl of this checkout; `cargo build --release -p delayrl` builds it), and
DIR on a file system every node sees. --address: a running cluster (`auto`, `HOST:PORT`,
`ray://HOST:10001`), `local` for a new one-machine cluster, or nothing: RAY_ADDRESS, then
the cluster last started on this machine, else a new local one (Ray's own rules).

Exit code: 0 once the table is written; 1 if some cell failed after its retries (the others
are kept); 2 for bad arguments.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path


class CellCrashed(RuntimeError):
    """A cell's process died or failed in a way a retry may fix (signal, I/O error)."""


class CellRefused(RuntimeError):
    """delayrl refused the cell (exit code 2: bad input); retrying cannot help."""


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="ray_grid.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", help="the reproduction, e.g. adrl-toy (see `delayrl reproduce --help`)")
    p.add_argument("--out", required=True, help="the grid's folder (shared by every node)")
    p.add_argument("--quick", action="store_true", help="the minutes-long version")
    p.add_argument("--seeds", type=int, help="seeds per cell group")
    p.add_argument("--table", help="ib-thesis: the thesis table (4.1 … 4.21, all, protocol)")
    p.add_argument("--protocol", help="ib-thesis: thesis or corrected")
    p.add_argument("--address", help="the Ray cluster (auto, HOST:PORT, ray://…, local)")
    p.add_argument("--num-cpus", type=int, help="CPUs of a new local cluster (--address local)")
    p.add_argument("--delayrl", help="path of the delayrl binary on every node")
    p.add_argument(
        "--cpus-per-cell", type=float, default=1.0, help="CPUs Ray reserves per cell (default 1)"
    )
    p.add_argument(
        "--retries", type=int, default=3, help="retries of a failed or lost cell (default 3)"
    )
    p.add_argument("--quiet", action="store_true", help="no line per finished cell")
    a = p.parse_args(argv)
    if a.seeds is not None and a.seeds < 1:
        p.error("--seeds must be >= 1")
    if a.retries < 0 or a.cpus_per_cell <= 0:
        p.error("--retries must be >= 0 and --cpus-per-cell > 0")
    return a


def find_delayrl(given):
    if given:
        path = Path(given)
    elif shutil.which("delayrl"):
        path = Path(shutil.which("delayrl"))
    else:
        path = Path(__file__).resolve().parent.parent / "target" / "release" / "delayrl"
    if not path.is_file():
        sys.exit(
            f"ray_grid.py: no delayrl binary at {path} "
            "(build it with `cargo build --release -p delayrl`, or pass --delayrl PATH)"
        )
    return str(path.resolve())


def grid_flags(a):
    flags = ["--quick"] if a.quick else []
    if a.seeds is not None:
        flags += ["--seeds", str(a.seeds)]
    for key in ("table", "protocol"):
        if getattr(a, key) is not None:
            flags += [f"--{key}", getattr(a, key)]
    return flags


def list_cells(delayrl, a):
    cmd = [delayrl, "reproduce", a.name, *grid_flags(a), "--list-cells"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        sys.exit(2)
    return [json.loads(line) for line in p.stdout.splitlines() if line.strip()]


def run_cell(cmd):
    """The body of a Ray task: one `delayrl reproduce … --cell ID` process."""
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode == 0:
        return p.stdout.strip()
    what = f"{' '.join(cmd)}: exit code {p.returncode}: {p.stderr.strip()}"
    if p.returncode == 2:
        raise CellRefused(what)
    raise CellCrashed(what)


def main(argv=None):
    a = parse_args(argv)
    delayrl = find_delayrl(a.delayrl)
    out = str(Path(a.out).resolve())
    cells = list_cells(delayrl, a)
    try:
        import ray
    except ImportError:
        sys.exit("ray_grid.py: Ray is not installed in this Python (pip install ray)")

    init = {"address": a.address, "include_dashboard": False, "log_to_driver": False}
    if a.address == "local" and a.num_cpus is not None:
        init["num_cpus"] = a.num_cpus
    ray.init(**init)
    task = ray.remote(run_cell).options(
        num_cpus=a.cpus_per_cell,
        max_retries=a.retries,
        retry_exceptions=[CellCrashed],
    )

    started = time.time()
    failed = []
    done = 0
    for phase in sorted({c["phase"] for c in cells}):
        ids = [c["id"] for c in cells if c["phase"] == phase]
        pending = {
            task.remote(
                [delayrl, "reproduce", a.name, *grid_flags(a), "--cell", i, "--out", out,
                 "--quiet", "--jobs", "1"]
            ): i
            for i in ids
        }
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                cell = pending.pop(ref)
                try:
                    ray.get(ref)
                    done += 1
                    if not a.quiet:
                        print(f"[{done}/{len(cells)}] {cell} done "
                              f"({time.time() - started:.0f} s)", flush=True)
                except Exception as e:  # the task's exception, after its retries
                    failed.append(cell)
                    print(f"cell {cell} failed: {e}", file=sys.stderr, flush=True)
        if failed:
            # phase 1 reads phase 0: stop here; rerunning this script finishes the grid
            print(f"ray_grid.py: {len(failed)} cell(s) failed ({', '.join(failed)}); "
                  f"the finished ones are kept in {out}: run the same command again",
                  file=sys.stderr)
            ray.shutdown()
            return 1
    ray.shutdown()

    p = subprocess.run([delayrl, "merge", out, "--out", out], capture_output=True, text=True)
    if p.returncode != 0:
        sys.stderr.write(p.stderr)
        return 1
    if not a.quiet:
        print(p.stdout, end="")
    print(f"{len(cells)} cells in {time.time() - started:.0f} s; table: "
          f"{os.path.join(out, 'table.md')}, report: {os.path.join(out, 'report.html')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
