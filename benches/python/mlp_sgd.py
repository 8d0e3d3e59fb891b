"""PyTorch side of benches/benches/mlp.rs: the same MLP training step with plain SGD
(zero_grad + forward + MSE + backward + SGD step), float32, 1 thread by default.

    python benches/python/mlp_sgd.py [--threads 1] [--repeats 15]

Prints one JSON line per net, median/min µs per step, timed like ../shared/baselines.
"""
import argparse, json, statistics, time
import torch
import torch.nn as nn
import torch.nn.functional as F

p = argparse.ArgumentParser()
p.add_argument("--threads", type=int, default=1)
p.add_argument("--repeats", type=int, default=15)
a = p.parse_args()
torch.set_num_threads(a.threads)

def mlp(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)

def bench(fn, repeats, sample_s=0.2):
    t0, n = time.perf_counter(), 0
    while n < 3 or time.perf_counter() - t0 < 0.5:
        fn(); n += 1
    inner = max(1, int(sample_s / ((time.perf_counter() - t0) / n)))
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t) / inner * 1e6)
    return {"median_us": statistics.median(out), "min_us": min(out)}

for name, sizes, batch in [("sac", [17, 256, 256, 6], 256), ("tiny", [6, 64, 64, 3], 64)]:
    torch.manual_seed(0)
    net = mlp(sizes)
    opt = torch.optim.SGD(net.parameters(), lr=1e-3)
    x, y = torch.randn(batch, sizes[0]), torch.randn(batch, sizes[-1])
    def step():
        opt.zero_grad(set_to_none=True)
        F.mse_loss(net(x), y).backward()
        opt.step()
    r = bench(step, a.repeats)
    print(json.dumps({"name": f"torch_mlp_{name}_train_step_sgd_f32", "threads": a.threads, **r}))
