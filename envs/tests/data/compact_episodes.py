"""Writes the compact episode files of this folder from ../shared/reference/<env>/episodes.jsonl.

Per episode it keeps the header (id, variant / action_dtype, initial_state, length, flags,
return) and per step only what a closed-loop replay compares: the action, state_after, obs,
reward and the flags. Dropped as derivable: `t`, `state_before` (the previous state_after),
and the applied torque/force. Numbers are copied unchanged (shortest round-trip repr).

    python3 envs/tests/data/compact_episodes.py ../shared/reference
"""
import json
import sys

ref = sys.argv[1]
for env in ["acrobot", "cartpole", "pendulum"]:
    out = []
    for line in open(f"{ref}/{env}/episodes.jsonl"):
        e = json.loads(line)
        keep = {k: e[k] for k in ["id", "policy", "initial_state", "length", "terminated", "truncated", "return"]}
        for k in ["variant", "action_dtype", "g", "sutton_barto_reward"]:
            if k in e:
                keep[k] = e[k]
        keep["steps"] = [[s["action"], s["state_after"], s["obs"], s["reward"], s["terminated"], s["truncated"]] for s in e["steps"]]
        out.append(json.dumps(keep, separators=(",", ":")))
    with open(f"{env}/episodes.jsonl", "w") as f:
        f.write("\n".join(out) + "\n")
