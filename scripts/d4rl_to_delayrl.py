#!/usr/bin/env python3
"""Convert a D4RL MuJoCo HDF5 file (e.g. hopper_medium-v2.hdf5) into a delayrl dataset.

    pip install h5py numpy safetensors
    python scripts/d4rl_to_delayrl.py hopper_medium-v2.hdf5 --env hopper --kind medium \
        --out hopper-medium-d4rl.safetensors
    delayrl dataset info hopper-medium-d4rl.safetensors

The layout is delayrl's (rl/src/dataset.rs, docs/datasets.md): the D4RL arrays
observations, actions, rewards, next_observations, terminals and timeouts, kept apart
(a timeout is a truncation, never a terminal), plus episode_starts (row 0 and every row
after a terminal or a timeout), as a .safetensors file with its metadata and a CRC-32 of
the arrays. D4RL's reference returns for the normalised score (datasets.md) are recorded
for hopper / halfcheetah / walker2d; pass --random-return / --expert-return otherwise.

Checked before anything is written: equal lengths, finite values, 0/1 flags, the task's
observation and action sizes (hopper 11/3, halfcheetah 17/6, walker2d 17/6). Files
without next_observations (D4RL's older ones) get them from the following row within an
episode; the last row of an episode then needs a next state D4RL did not store, so it is
dropped and the row before it marked as a timeout. The output is written to a temporary
file and renamed into place.
"""
import argparse
import os
import sys
import zlib

import numpy as np

# D4RL's reference returns of the v2 MuJoCo tasks (D4RL infos.py; docs/datasets.md).
D4RL_REFS = {
    "hopper": (-20.272305, 3234.3),
    "halfcheetah": (-280.178953, 12135.0),
    "walker2d": (1.629008, 4592.3),
}
DIMS = {"hopper": (11, 3), "halfcheetah": (17, 6), "walker2d": (17, 6)}
ORDER = ["observations", "actions", "rewards", "next_observations", "terminals",
         "timeouts", "episode_starts"]


def fail(msg):
    print(f"d4rl_to_delayrl: {msg}", file=sys.stderr)
    sys.exit(2)


def convert(src, env):
    """The delayrl arrays of a D4RL-style mapping of numpy arrays."""
    for k in ("observations", "actions", "rewards", "terminals"):
        if k not in src:
            fail(f"the file has no `{k}` array")
    obs = np.asarray(src["observations"], dtype=np.float32)
    act = np.asarray(src["actions"], dtype=np.float32)
    rew = np.asarray(src["rewards"], dtype=np.float32).reshape(-1)
    term = np.asarray(src["terminals"]).reshape(-1).astype(bool)
    n = len(rew)
    tout = (np.asarray(src["timeouts"]).reshape(-1).astype(bool) if "timeouts" in src
            else np.zeros(n, dtype=bool))
    if obs.ndim != 2 or act.ndim != 2:
        fail(f"observations {obs.shape} and actions {act.shape} must be [N, dim]")
    for name, a in (("observations", obs), ("actions", act), ("terminals", term),
                    ("timeouts", tout)):
        if len(a) != n:
            fail(f"`{name}` has {len(a)} rows, `rewards` {n}")
    if env in DIMS and (obs.shape[1], act.shape[1]) != DIMS[env]:
        fail(f"{env} has |S|, |A| = {DIMS[env]}, the file {obs.shape[1]}, {act.shape[1]}")
    if "next_observations" in src:
        nxt = np.asarray(src["next_observations"], dtype=np.float32)
        if nxt.shape != obs.shape:
            fail(f"next_observations {nxt.shape} vs observations {obs.shape}")
        keep = np.ones(n, dtype=bool)
    else:
        # s' of row i is s of row i+1 unless row i ends its episode
        ends = term | tout
        nxt = np.empty_like(obs)
        nxt[:-1] = obs[1:]
        nxt[-1] = obs[-1]
        keep = ~tout.copy()
        keep[-1] = term[-1]  # the file's last row has no stored successor
        # the row before a dropped one now ends its episode by truncation
        dropped = np.nonzero(~keep)[0]
        prev = dropped[dropped > 0] - 1
        tout = tout.copy()
        tout[prev[~ends[prev]]] = True
    obs, act, rew, nxt, term, tout = (a[keep] for a in (obs, act, rew, nxt, term, tout))
    for name, a in (("observations", obs), ("actions", act), ("rewards", rew),
                    ("next_observations", nxt)):
        bad = np.nonzero(~np.isfinite(a.reshape(len(a), -1)).all(axis=1))[0]
        if len(bad):
            fail(f"`{name}` row {bad[0]} is not finite")
    both = term & tout
    tout = tout & ~both  # a terminal wins: never bootstrap through it
    starts = np.zeros(len(rew), dtype=bool)
    starts[0] = True
    starts[1:] = (term | tout)[:-1]
    return {
        "observations": obs, "actions": act, "rewards": rew, "next_observations": nxt,
        "terminals": term.astype(np.uint8), "timeouts": tout.astype(np.uint8),
        "episode_starts": starts.astype(np.uint8),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("src", help="D4RL .hdf5 file")
    p.add_argument("--env", required=True, help="delayrl env name, e.g. hopper")
    p.add_argument("--kind", required=True, help="random | medium | medium-replay | expert | medium-expert")
    p.add_argument("--out", required=True, help="output .safetensors file")
    p.add_argument("--random-return", type=float)
    p.add_argument("--expert-return", type=float)
    a = p.parse_args()
    if not a.out.endswith(".safetensors"):
        fail(f"--out {a.out}: a dataset file is named *.safetensors")
    import h5py
    from safetensors.numpy import save_file

    try:
        with h5py.File(a.src, "r") as f:
            arrays = convert({k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}, a.env)
    except OSError as e:
        fail(f"{a.src}: not a readable HDF5 file ({e})")
    lo, hi = D4RL_REFS.get(a.env, (a.random_return, a.expert_return))
    lo = a.random_return if a.random_return is not None else lo
    hi = a.expert_return if a.expert_return is not None else hi
    crc = 0
    for k in ORDER:
        crc = zlib.crc32(np.ascontiguousarray(arrays[k]).tobytes(), crc)
    meta = {
        "format": "delayrl-dataset", "version": "1", "env": a.env, "kind": a.kind,
        "source": f"D4RL file {os.path.basename(a.src)} (scripts/d4rl_to_delayrl.py)",
        "seed": "0", "checksum": f"{crc:08x}",
    }
    if lo is not None:
        meta["random_return"] = repr(float(lo))
    if hi is not None:
        meta["expert_return"] = repr(float(hi))
    tmp = f"{a.out}.tmp{os.getpid()}"
    try:
        save_file({k: np.ascontiguousarray(v) for k, v in arrays.items()}, tmp, metadata=meta)
        os.replace(tmp, a.out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"{a.out}: {len(arrays['rewards'])} transitions, "
          f"{int(arrays['terminals'].sum())} terminals, {int(arrays['timeouts'].sum())} timeouts")


if __name__ == "__main__":
    main()
