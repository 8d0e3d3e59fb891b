"""PyTorch side of the belief-transformer benchmark: one training step and one acting forward.

    target/venv-torch/bin/python benches/python/bench_belief_transformer.py \
        [--shape vdpo|dfbt32|dfbt128|all] [--threads 1[,2]] [--repeats N] [--warmup 3]

Model (pre-LN causal transformer, GPT-2 style), float32, CPU:
  token i (i = 0..Δ-1) = Linear(state_dim + action_dim -> d)([s_{t-Δ}; a_{t-Δ+i}])
                         + Embedding(Δ, d)(i)
  -> LayerNorm(d)
  -> `layers` x nn.TransformerEncoderLayer(d, heads, dim_feedforward=ff, dropout=0,
                                           activation="gelu", batch_first=True, norm_first=True)
     in an nn.TransformerEncoder, causal mask (nn.Transformer.generate_square_subsequent_mask,
     passed as mask=, is_causal=True)
  -> LayerNorm(d) -> Linear(d -> state_dim): the Δ forecast states [B, Δ, state_dim].
Loss: MSE against a fixed random target [B, Δ, state_dim]; AdamW(lr 1e-4, weight_decay 1e-4).

Timed (microseconds per call, median and min over the repeats):
  train_step_us  opt.zero_grad + forward + loss + backward + opt.step at batch B, train mode
  infer_one_us   forward of one view (batch 1) under torch.no_grad() in eval mode: the cost of
                 acting once per environment step
Timing: `--warmup` calls (default 3) are run and discarded, then each repeat times `inner`
calls with time.perf_counter and divides; inner is 1 unless one call is shorter than
--min-sample-ms (then enough calls to last about that long). Each result also records the
main thread's CPU time per call (with one thread, equal to wall time when the process was
never descheduled) and how many cores other processes kept busy meanwhile (from /proc/stat).

fwd_flops counts matmul FLOPs of one forward at batch B (fwd_flops_one: at batch 1):
per token, per layer 2 (4 d^2 + 2 d ff) for the projections and feed-forward plus 2 * 2 Δ d
for the attention scores and the weighted sum (full Δ x Δ, as a dense kernel computes it);
plus the embedding 2 (state_dim + action_dim) d and the head 2 d state_dim per token.
Prints one JSON line.
"""
import argparse
import json
import math
import os
import platform
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

SHAPES = {
    # name: layers, heads, d, ff, delta, batch, state_dim, action_dim, default repeats
    "vdpo": dict(layers=3, heads=1, d=256, ff=256, delta=25, batch=256, state_dim=11,
                 action_dim=3, repeats=10),
    "dfbt32": dict(layers=3, heads=1, d=256, ff=256, delta=32, batch=256, state_dim=11,
                   action_dim=3, repeats=10),
    "dfbt128": dict(layers=10, heads=4, d=256, ff=256, delta=128, batch=256, state_dim=11,
                    action_dim=3, repeats=3),
}


class BeliefTransformer(nn.Module):
    def __init__(self, layers, heads, d, ff, delta, state_dim, action_dim):
        super().__init__()
        self.delta = delta
        self.embed = nn.Linear(state_dim + action_dim, d)
        self.pos = nn.Embedding(delta, d)
        self.ln_in = nn.LayerNorm(d)
        block = nn.TransformerEncoderLayer(d, heads, dim_feedforward=ff, dropout=0.0,
                                           activation="gelu", batch_first=True,
                                           norm_first=True)
        self.blocks = nn.TransformerEncoder(block, layers, enable_nested_tensor=False)
        self.ln_out = nn.LayerNorm(d)
        self.head = nn.Linear(d, state_dim)
        self.register_buffer("mask", nn.Transformer.generate_square_subsequent_mask(delta),
                             persistent=False)
        self.register_buffer("positions", torch.arange(delta), persistent=False)

    def forward(self, s, a):
        # s: [B, state_dim] = s_{t-Δ};  a: [B, Δ, action_dim] = a_{t-Δ}..a_{t-1}
        b = s.shape[0]
        tokens = torch.cat([s.unsqueeze(1).expand(b, self.delta, s.shape[1]), a], dim=2)
        h = self.embed(tokens) + self.pos(self.positions)
        h = self.ln_in(h)
        h = self.blocks(h, mask=self.mask, is_causal=True)
        return self.head(self.ln_out(h))


def fwd_flops(layers, d, ff, delta, batch, state_dim, action_dim):
    per_token_layer = 2 * (4 * d * d + 2 * d * ff) + 2 * 2 * delta * d
    per_token = layers * per_token_layer + 2 * (state_dim + action_dim) * d + 2 * d * state_dim
    return batch * delta * per_token


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def busy_cpu_s():
    """Busy CPU-seconds of the whole machine (first line of /proc/stat), or None."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:8]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq = v
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


def own_cpu_s():
    t = os.times()
    return t.user + t.system


def measure(fn, repeats, warmup, min_sample_s):
    """Microseconds per call of fn(): median/min/max over `repeats` samples."""
    t0 = time.perf_counter()
    for _ in range(warmup):
        fn()
    per_call = (time.perf_counter() - t0) / max(warmup, 1)
    inner = max(1, math.ceil(min_sample_s / max(per_call, 1e-9))) if per_call < min_sample_s else 1
    wall, cpu = [], []
    b0, p0, w0 = busy_cpu_s(), own_cpu_s(), time.perf_counter()
    for _ in range(repeats):
        c = time.thread_time()
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        wall.append((time.perf_counter() - t) / inner * 1e6)
        cpu.append((time.thread_time() - c) / inner * 1e6)
    elapsed = time.perf_counter() - w0
    b1, p1 = busy_cpu_s(), own_cpu_s()
    foreign = None
    if b0 is not None and b1 is not None:
        foreign = round(max(0.0, (b1 - b0) - (p1 - p0)) / max(elapsed, 1e-9), 3)
    return {
        "median": statistics.median(wall),
        "min": min(wall),
        "max": max(wall),
        "n": repeats,
        "inner": inner,
        "main_thread_cpu_median": statistics.median(cpu),
        "foreign_cores": foreign,
    }


def bench_shape(name, threads, repeats, warmup, min_sample_s):
    cfg = SHAPES[name]
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    L, H, D, FF, T, B = (cfg[k] for k in ("layers", "heads", "d", "ff", "delta", "batch"))
    S, A = cfg["state_dim"], cfg["action_dim"]
    model = BeliefTransformer(L, H, D, FF, T, S, A)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-4)
    s = torch.randn(B, S)
    a = torch.randn(B, T, A)
    target = torch.randn(B, T, S)
    s1, a1 = s[:1].clone(), a[:1].clone()

    def train_step():
        opt.zero_grad(set_to_none=True)
        loss = F.mse_loss(model(s, a), target)
        loss.backward()
        opt.step()

    def infer_one():
        with torch.no_grad():
            model(s1, a1)

    model.train()
    train = measure(train_step, repeats, warmup, min_sample_s)
    model.eval()
    infer = measure(infer_one, max(repeats, 10), warmup, min_sample_s)
    params = sum(p.numel() for p in model.parameters())
    flops = fwd_flops(L, D, FF, T, B, S, A)
    flops_one = fwd_flops(L, D, FF, T, 1, S, A)
    return {
        "shape": name,
        "threads": torch.get_num_threads(),
        "layers": L, "heads": H, "d": D, "ff": FF, "delta": T, "batch": B,
        "state_dim": S, "action_dim": A,
        "train_step_us": train,
        "infer_one_us": infer,
        "params": params,
        "fwd_flops": flops,
        "fwd_flops_one": flops_one,
        # achieved rate, counting a training step as ~3 forwards (forward + 2x for backward)
        "train_gflops_3x_fwd": round(3 * flops / (train["median"] * 1e3), 2),
        "infer_one_gflops": round(flops_one / (infer["median"] * 1e3), 2),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", default="all", choices=sorted(SHAPES) + ["all"])
    ap.add_argument("--threads", default="1", help="comma list of thread counts (default 1)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="timed repeats per measurement (default: 10, dfbt128 3; "
                         "infer_one takes at least 10)")
    ap.add_argument("--warmup", type=int, default=3, help="discarded calls before timing")
    ap.add_argument("--min-sample-ms", type=float, default=50.0,
                    help="calls shorter than this are timed in groups lasting about this long")
    args = ap.parse_args()
    threads = [int(x) for x in args.threads.split(",") if x.strip()]
    names = list(SHAPES) if args.shape == "all" else [args.shape]
    results = []
    for t in threads:
        for n in names:
            reps = args.repeats if args.repeats is not None else SHAPES[n]["repeats"]
            results.append(bench_shape(n, t, reps, args.warmup, args.min_sample_ms / 1e3))
    print(json.dumps({
        "bench": "belief_transformer",
        "torch": torch.__version__,
        "python": platform.python_version(),
        "cpu": cpu_model(),
        "logical_cpus": os.cpu_count(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "units": "microseconds per call",
        "results": results,
    }))


if __name__ == "__main__":
    main()
