"""PyTorch side of an offline-RL benchmark: one CQL-SAC step, one IQL step, one BC step.

    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 python benches/python/bench_offline_updates.py \
        [--only cql,iql,bc,floor] [--repeats 15]

Reference: CORL (Tarasov et al. 2022, "CORL: Research-oriented Deep Offline Reinforcement Learning
Library"), github.com/tinkoff-ai/CORL @ 6afec90, algorithms/offline/cql.py (ContinuousCQL.train, its
TrainConfig defaults for locomotion), algorithms/offline/iql.py (ImplicitQLearning.train) and
algorithms/offline/any_percent_bc.py (BC.train). CQL: Kumar et al. 2020; IQL: Kostrikov et al. 2021.
The code below is written from scratch in the same structure: nn.Sequential networks, one Adam per
network, torch.distributions for the policies, the reference's order of forwards, backwards and steps.

Shapes and data (all workloads): float32, CPU, one thread, batch B = 256, Hopper shapes (obs 11,
act 3), action box [-1, 1] (max_action 1). One batch, built once outside the timed function, seed 0:
s [256, 11] and s' [256, 11] standard normal (CORL normalises states), a [256, 3] uniform in (-1, 1),
r [256, 1] standard normal, d [256, 1] 0/1 with P(1) = 0.01. Every call is one update on that same
batch; the weights, Adam moments, log alpha and the learning-rate schedule carry over between calls.
Each workload's networks are built after torch.manual_seed(0).

  cql_update   one ContinuousCQL.train call with CORL's defaults (policy lr 3e-5, Q lr 3e-4, Adam,
               gamma 0.99, soft_target_update_rate 5e-3 every step, automatic entropy tuning with
               log alpha = Scalar(0) and Adam lr 3e-5, alpha_multiplier 1, target entropy -3,
               backup_entropy False, cql_max_target_backup False, cql_importance_sample True,
               cql_lagrange False, cql_alpha 10, cql_temp 1, cql_n_actions 10, clip diff +-inf,
               bc_steps 0 (so the Q branch of the policy loss from the first call on)).
               Actor: TanhGaussianPolicy, s -> 256 -> 256 -> 256 -> 6 (ReLU after the three hidden
               layers), split into mean [.., 3] and raw log std [.., 3]; log std = m * raw + o with
               two learnable scalars m (init 1) and o (init -1), CORL's log_std_multiplier /
               log_std_offset, both in the actor's Adam; then clamp to [-20, 2], std = exp;
               TransformedDistribution(Normal(mean, std), TanhTransform(cache_size=1)): rsample
               z = mean + std * eps, a = tanh z, log pi = sum_j [Normal.log_prob(z_j)
               - 2 (log 2 - z_j - softplus(-2 z_j))] (torch's TanhTransform log|det J|), action =
               1.0 * a. Critics: FullyConnectedQFunction, cat(s, a) [.., 14] -> 256 -> 256 -> 256
               -> 1, ReLU, output squeezed to [B]; a [B, K, 3] action tensor repeats s K times
               (unsqueeze + repeat_interleave) and runs as one [B K, 14] batch, reshaped to [B, K].
               Init: every hidden Linear orthogonal(gain sqrt 2), bias 0; the last Linear
               orthogonal(gain 1e-2), bias 0 (critics and actor). Target critics: deepcopy of the
               online critics (requires_grad left on, as in CORL), Polyak
               `t.data.copy_((1 - tau) t.data + tau p.data)` per parameter.
               One call, in CORL's order (every loss is built on the pre-step parameters, then
               the three optimiser steps, then Polyak):
                 1. a~, log pi = pi(s) (rsample, graph);
                 2. alpha loss = -mean(log alpha * (log pi - 3).detach()); alpha = exp(log alpha)
                    * 1 (with graph);
                 3. policy loss = mean(alpha log pi - min(Q1(s, a~), Q2(s, a~)));
                 4. Q1(s, a), Q2(s, a) [B]; a'~, _ = pi(s') (graph, as CORL: no no_grad);
                    y = r + (1 - d) 0.99 min(Qbar1, Qbar2)(s', a'~) (no entropy term), detached;
                    TD_k = mean_b (Q_k(s, a) - y)^2;
                 5. CQL penalty: 10 uniform actions [B, 10, 3] in (-1, 1); 10 policy samples at
                    s and 10 at s' (pi on s repeated to [B, 10, 11], graph built, then actions
                    and log-probs detached); all 30 scored by Q_k at s ([B, 10] each, 6 critic
                    forwards of 2560 rows); Q_cat,k = cat(Q_k(s, a_rand) - log(0.5^3),
                    Q_k(s, a_next) - log pi(a_next | s'), Q_k(s, a_cur) - log pi(a_cur | s))
                    [B, 30]; penalty_k = 10 * mean_b(1 * logsumexp(Q_cat,k / 1, dim=1)
                    - Q_k(s, a)) (the logsumexp runs over the 30 actions of each state, dim 1;
                    checked once outside the timing); Q loss = TD_1 + TD_2 + penalty_1 + penalty_2;
                 6. alpha: zero_grad, backward, Adam step; actor: zero_grad, policy-loss
                    backward (through both critics too, whose grads are zeroed next), Adam step;
                    critics: zero_grad both, Q-loss backward(retain_graph=True), two Adam steps;
                 7. Polyak on both target critics.
  iql_update   one ImplicitQLearning.train call with CORL's defaults: iql_tau 0.7, beta 3,
               exp-advantage clamped at max 100, gamma 0.99, tau 5e-3, Adam 3e-4 for V, twin Q
               (one Adam over both) and actor, the actor's lr on CosineAnnealingLR(T_max = 1e6)
               stepped once per call. V: s -> 256 -> 256 -> 1 squeezed; TwinQ: two cat(s, a) -> 256
               -> 256 -> 1 squeezed; GaussianPolicy: s -> 256 -> 256 -> 3 -> tanh (mean) and a
               state-independent log std Parameter [3] (init 0) clamped to [-20, 2], Normal(mean,
               std); ReLU hidden activations, PyTorch's default Linear init everywhere (as CORL);
               target TwinQ = deepcopy with requires_grad_(False). One call, in CORL's order:
                 1. V(s') under no_grad (before the V step, as CORL);
                 2. no_grad min(Qbar1, Qbar2)(s, a); u = that - V(s); V loss = mean(|0.7 -
                    1[u < 0]| u^2); V zero_grad, backward, step;
                 3. y = r + (1 - d) 0.99 V(s') [B]; Q loss = (mean_b (Q1(s, a) - y)^2 + mean_b
                    (Q2(s, a) - y)^2) / 2 (CORL: sum of the two MSEs divided by 2, i.e. the mean
                    over the critics); Q zero_grad, backward, step; Polyak of the target TwinQ;
                 4. w = min(exp(3 u.detach()), 100) with u from step 2 (pre-step V and Qbar);
                    policy loss = mean_b(w * -sum_j Normal(mean(s), std).log_prob(a)_j) (the DATA
                    action); actor zero_grad, backward, step; scheduler step.
  bc_update    one any_percent_bc BC.train call: actor s -> 256 -> 256 -> 3 -> tanh (ReLU hidden,
               default init), times max_action 1; loss = F.mse_loss(pi(s), a) (mean over B x 3);
               Adam 3e-4 zero_grad, backward, step.

How this differs from CORL, and why:
  * CPU and one thread (CORL's default device is cuda).
  * No per-call logging: CORL's train() returns a dict of .item() values (CQL: about 25 scalars
    plus torch.std over the [B, 31] Q concatenation; IQL 3; BC 1) that the training loop sends to
    wandb every step; we only keep the loss tensors and read them after the timing. The D4RL
    replay sampling (index + gather) is not timed either: the batch is prebuilt.
  * CQL actor init: the brief for this benchmark asks for CORL's orthogonal scheme on the actor
    too. At this commit CORL's TanhGaussianPolicy calls init_module_weights(base_network) without
    passing orthogonal_init, so its hidden layers keep PyTorch's default init and its last layer
    gets xavier_uniform(gain 1e-2), bias 0. Initialisation changes no work.
  * CQL: the brief's settings equal CORL's locomotion defaults (3 hidden layers in both the actor
    and the critics, q_n_hidden_layers = 3), so no other setting differs. The alpha-prime Scalar
    and its Adam, which CORL builds but does not use without cql_lagrange, are not built.
  * The Q(s, a_data) column that CORL concatenates only for its cql_std log is not computed.

Timing: ../shared/baselines/benchutil.py (warm-up, ~0.2 s samples, median/min, the main thread's CPU
time and other processes' load per sample) when it is found, else the same method inline. Prints one
JSON line per workload, times in µs per call, then a `meta` line.
"""
import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch.distributions import Normal, TanhTransform, TransformedDistribution  # noqa: E402
from torch.optim.lr_scheduler import CosineAnnealingLR  # noqa: E402

_BASELINES = Path(__file__).resolve().parents[3] / "shared" / "baselines"
sys.path.insert(0, str(_BASELINES))
try:
    import benchutil as bu  # noqa: E402
except ImportError:  # run outside the project's layout: the same method, without the load probe
    bu = None

OBS, ACT, BATCH, HIDDEN = 11, 3, 256, 256
MAX_ACTION = 1.0
GAMMA, TAU = 0.99, 5e-3
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
# CQL (CORL cql.py TrainConfig, locomotion)
CQL_POLICY_LR, CQL_QF_LR = 3e-5, 3e-4
TARGET_ENTROPY = -float(ACT)
ALPHA_MULTIPLIER = 1.0
CQL_N_ACTIONS, CQL_ALPHA, CQL_TEMP = 10, 10.0, 1.0
CQL_CLIP_MIN, CQL_CLIP_MAX = -math.inf, math.inf
BC_STEPS = 0
# IQL (CORL iql.py)
IQL_LR, IQL_TAU, IQL_BETA, EXP_ADV_MAX, IQL_MAX_STEPS = 3e-4, 0.7, 3.0, 100.0, 1_000_000
# BC (CORL any_percent_bc.py)
BC_LR = 3e-4


def bench_us(fn, repeats, sample_s=0.2):
    if bu is not None:
        r = bu.bench_us(fn, repeats=repeats, sample_s=sample_s)
        return {"median_us": r["median"], "min_us": r["min"], "max_us": r["max"], "inner": r["inner"],
                "cpu_median_us": r["main_thread_cpu"]["median"],
                "median_foreign_cores": r["median_foreign_cores"], "kept_contended": r["kept_contended"]}
    t0, n = time.perf_counter(), 0
    while n < 3 or time.perf_counter() - t0 < 0.5:
        fn()
        n += 1
    inner = max(1, int(sample_s / ((time.perf_counter() - t0) / n)))
    out, cpu = [], []
    for _ in range(repeats):
        c, t = time.thread_time(), time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t) / inner * 1e6)
        cpu.append((time.thread_time() - c) / inner * 1e6)
    return {"median_us": statistics.median(out), "min_us": min(out), "max_us": max(out), "inner": inner,
            "cpu_median_us": statistics.median(cpu)}


def emit(name, threads, r, **extra):
    print(json.dumps({"name": name, "threads": threads, **r, **extra}), flush=True)


def n_params(*modules):
    return sum(p.numel() for m in modules for p in m.parameters())


def polyak(target, source, tau):
    """CORL's soft_update: per parameter, t.data <- (1 - tau) t.data + tau p.data."""
    for tp, p in zip(target.parameters(), source.parameters()):
        tp.data.copy_((1.0 - tau) * tp.data + tau * p.data)


def mlp(dims, out_act=None):
    """Linear/ReLU stack over `dims`; an optional activation after the last Linear."""
    layers = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


def orthogonal_init(seq):
    """CORL's init_module_weights(orthogonal_init=True): hidden Linears orthogonal(sqrt 2), the last
    Linear orthogonal(1e-2), all biases 0."""
    linears = [m for m in seq if isinstance(m, nn.Linear)]
    for lin in linears[:-1]:
        nn.init.orthogonal_(lin.weight, gain=math.sqrt(2.0))
        nn.init.constant_(lin.bias, 0.0)
    nn.init.orthogonal_(linears[-1].weight, gain=1e-2)
    nn.init.constant_(linears[-1].bias, 0.0)


def repeat_rows(x, k):
    """[B, D] -> [B, k, D], each row k times (CORL's extend_and_repeat)."""
    return x.unsqueeze(1).repeat_interleave(k, dim=1)


def adam_step(opt, loss, retain_graph=False):
    opt.zero_grad()
    loss.backward(retain_graph=retain_graph)
    opt.step()


# --- CQL -----------------------------------------------------------------------------------------
class LearnedScalar(nn.Module):
    def __init__(self, value):
        super().__init__()
        self.value = nn.Parameter(torch.tensor(value, dtype=torch.float32))

    def forward(self):
        return self.value


class CqlActor(nn.Module):
    """s -> 256 -> 256 -> 256 -> 2 act; (mean, raw log std) split; tanh-squashed Gaussian."""

    def __init__(self):
        super().__init__()
        self.body = mlp([OBS, HIDDEN, HIDDEN, HIDDEN, 2 * ACT])
        orthogonal_init(self.body)
        self.log_std_scale = LearnedScalar(1.0)
        self.log_std_shift = LearnedScalar(-1.0)

    def forward(self, s, repeat=None):
        if repeat is not None:
            s = repeat_rows(s, repeat)
        mean, raw = torch.split(self.body(s), ACT, dim=-1)
        log_std = (self.log_std_scale() * raw + self.log_std_shift()).clamp(LOG_STD_MIN, LOG_STD_MAX)
        dist = TransformedDistribution(Normal(mean, log_std.exp()), TanhTransform(cache_size=1))
        a = dist.rsample()
        return MAX_ACTION * a, dist.log_prob(a).sum(dim=-1)


class CqlCritic(nn.Module):
    """cat(s, a) -> 256 -> 256 -> 256 -> 1, squeezed; [B, K, act] actions give [B, K]."""

    def __init__(self):
        super().__init__()
        self.body = mlp([OBS + ACT, HIDDEN, HIDDEN, HIDDEN, 1])
        orthogonal_init(self.body)

    def forward(self, s, a):
        if a.ndim == 3:
            b, k = a.shape[0], a.shape[1]
            q = self.body(torch.cat([repeat_rows(s, k).reshape(-1, OBS), a.reshape(-1, ACT)], dim=-1))
            return q.squeeze(-1).reshape(b, k)
        return self.body(torch.cat([s, a], dim=-1)).squeeze(-1)


class Cql:
    def __init__(self):
        self.actor = CqlActor()
        self.q1, self.q2 = CqlCritic(), CqlCritic()
        self.q1_targ, self.q2_targ = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        self.log_alpha = LearnedScalar(0.0)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=CQL_POLICY_LR)
        self.q1_opt = torch.optim.Adam(self.q1.parameters(), lr=CQL_QF_LR)
        self.q2_opt = torch.optim.Adam(self.q2.parameters(), lr=CQL_QF_LR)
        self.alpha_opt = torch.optim.Adam(self.log_alpha.parameters(), lr=CQL_POLICY_LR)
        self.it = 0
        self.last = {}

    def penalty(self, q_cat, q_data):
        ood = torch.logsumexp(q_cat / CQL_TEMP, dim=1) * CQL_TEMP
        return torch.clamp(ood - q_data, CQL_CLIP_MIN, CQL_CLIP_MAX).mean() * CQL_ALPHA

    def update(self, b):
        s, a, r, s2, d = b["s"], b["a"], b["r"], b["s2"], b["d"]
        self.it += 1
        # 1-3: actor sample, alpha loss, policy loss
        a_new, logp = self.actor(s)
        alpha_loss = -(self.log_alpha() * (logp + TARGET_ENTROPY).detach()).mean()
        alpha = self.log_alpha().exp() * ALPHA_MULTIPLIER
        if self.it <= BC_STEPS:
            raise NotImplementedError("bc_steps = 0 in this benchmark")
        policy_loss = (alpha * logp - torch.min(self.q1(s, a_new), self.q2(s, a_new))).mean()
        # 4: TD part
        q1_data, q2_data = self.q1(s, a), self.q2(s, a)
        a_next, _logp_next = self.actor(s2)
        q_next = torch.min(self.q1_targ(s2, a_next), self.q2_targ(s2, a_next)).unsqueeze(-1)
        y = (r + (1.0 - d) * GAMMA * q_next.detach()).squeeze(-1)
        td1, td2 = F.mse_loss(q1_data, y.detach()), F.mse_loss(q2_data, y.detach())
        # 5: CQL penalty over 3 x 10 sampled actions per state
        a_rand = a.new_empty((BATCH, CQL_N_ACTIONS, ACT)).uniform_(-1.0, 1.0)
        a_cur, logp_cur = self.actor(s, repeat=CQL_N_ACTIONS)
        a_nxt, logp_nxt = self.actor(s2, repeat=CQL_N_ACTIONS)
        a_cur, logp_cur, a_nxt, logp_nxt = a_cur.detach(), logp_cur.detach(), a_nxt.detach(), logp_nxt.detach()
        log_unif = math.log(0.5 ** ACT)
        cats = []
        for q in (self.q1, self.q2):
            cats.append(torch.cat([q(s, a_rand) - log_unif, q(s, a_nxt) - logp_nxt, q(s, a_cur) - logp_cur], dim=1))
        pen1, pen2 = self.penalty(cats[0], q1_data), self.penalty(cats[1], q2_data)
        q_loss = td1 + td2 + pen1 + pen2
        # 6: steps, CORL's order
        adam_step(self.alpha_opt, alpha_loss)
        adam_step(self.actor_opt, policy_loss)
        self.q1_opt.zero_grad()
        self.q2_opt.zero_grad()
        q_loss.backward(retain_graph=True)
        self.q1_opt.step()
        self.q2_opt.step()
        # 7: targets
        polyak(self.q1_targ, self.q1, TAU)
        polyak(self.q2_targ, self.q2, TAU)
        self.last = {"q_loss": q_loss, "td1": td1, "pen1": pen1, "policy_loss": policy_loss, "cat": cats[0],
                     "q1_data": q1_data}


def check_cql_penalty(cql, b):
    """Outside the timing: shapes of one update, and penalty_1 against an explicit per-state loop."""
    cql.update(b)
    cat, q_data = cql.last["cat"].detach(), cql.last["q1_data"].detach()
    assert cat.shape == (BATCH, 3 * CQL_N_ACTIONS), cat.shape
    assert q_data.shape == (BATCH,), q_data.shape
    ref = sum(CQL_TEMP * math.log(sum(math.exp(float(v) / CQL_TEMP) for v in cat[i])) - float(q_data[i])
              for i in range(BATCH)) / BATCH * CQL_ALPHA
    got = float(cql.last["pen1"].detach())
    assert abs(got - ref) <= 1e-4 * max(1.0, abs(ref)), (got, ref)
    return got


# --- IQL -----------------------------------------------------------------------------------------
class IqlTwinQ(nn.Module):
    def __init__(self):
        super().__init__()
        self.q1 = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])
        self.q2 = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])

    def both(self, s, a):
        sa = torch.cat([s, a], dim=1)
        return self.q1(sa).squeeze(-1), self.q2(sa).squeeze(-1)

    def forward(self, s, a):
        return torch.min(*self.both(s, a))


class IqlPolicy(nn.Module):
    """s -> 256 -> 256 -> act -> tanh = mean; state-independent log std."""

    def __init__(self):
        super().__init__()
        self.mean = mlp([OBS, HIDDEN, HIDDEN, ACT], out_act=nn.Tanh())
        self.log_std = nn.Parameter(torch.zeros(ACT, dtype=torch.float32))

    def forward(self, s):
        return Normal(self.mean(s), torch.exp(self.log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)))


class Iql:
    def __init__(self):
        self.qf = IqlTwinQ()
        self.qf_targ = copy.deepcopy(self.qf).requires_grad_(False)
        self.vf = mlp([OBS, HIDDEN, HIDDEN, 1])
        self.actor = IqlPolicy()
        self.v_opt = torch.optim.Adam(self.vf.parameters(), lr=IQL_LR)
        self.q_opt = torch.optim.Adam(self.qf.parameters(), lr=IQL_LR)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=IQL_LR)
        self.actor_sched = CosineAnnealingLR(self.actor_opt, IQL_MAX_STEPS)
        self.last = {}

    def update(self, b):
        s, a, r, s2, d = b["s"], b["a"], b["r"], b["s2"], b["d"]
        with torch.no_grad():
            v_next = self.vf(s2).squeeze(-1)
        # V: expectile regression to the target twin-Q minimum
        with torch.no_grad():
            q_targ = self.qf_targ(s, a)
        u = q_targ - self.vf(s).squeeze(-1)
        v_loss = torch.mean(torch.abs(IQL_TAU - (u < 0).float()) * u ** 2)
        adam_step(self.v_opt, v_loss)
        # Q: MSE to r + gamma (1 - d) V(s'), mean of the two critics' MSEs
        r, d = r.squeeze(-1), d.squeeze(-1)
        y = r + (1.0 - d.float()) * GAMMA * v_next.detach()
        qs = self.qf.both(s, a)
        q_loss = sum(F.mse_loss(q, y) for q in qs) / len(qs)
        adam_step(self.q_opt, q_loss)
        polyak(self.qf_targ, self.qf, TAU)
        # actor: advantage-weighted log-likelihood of the data action
        w = torch.exp(IQL_BETA * u.detach()).clamp(max=EXP_ADV_MAX)
        nll = -self.actor(s).log_prob(a).sum(-1, keepdim=False)
        policy_loss = torch.mean(w * nll)
        adam_step(self.actor_opt, policy_loss)
        self.actor_sched.step()
        self.last = {"v_loss": v_loss, "q_loss": q_loss, "policy_loss": policy_loss}


# --- BC ------------------------------------------------------------------------------------------
class Bc:
    def __init__(self):
        self.actor = mlp([OBS, HIDDEN, HIDDEN, ACT], out_act=nn.Tanh())
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=BC_LR)
        self.last = None

    def update(self, b):
        loss = F.mse_loss(MAX_ACTION * self.actor(b["s"]), b["a"])
        adam_step(self.opt, loss)
        self.last = loss


def gemm_floor_shapes(kind):
    """Every matrix product of one update, (m, k, n) for [m, k] @ [k, n]: the list
    benches/benches/offline.rs times with faer (per layer [m, i] -> [m, o]: the forward, the
    weight gradient and, above the first layer, the input gradient)."""
    def mlp(d_in, hidden, depth, d_out):
        return [(d_in, hidden)] + [(hidden, hidden)] * (depth - 1) + [(hidden, d_out)]

    def fwd_bwd(out, m, layers):
        for idx, (i, o) in enumerate(layers):
            out += [(m, i, o), (i, m, o)] + ([(m, o, i)] if idx > 0 else [])

    def fwd(out, m, layers):
        out += [(m, i, o) for i, o in layers]

    out = []
    if kind == "cql":
        critic, actor = mlp(OBS + ACT, 256, 3, 1), mlp(OBS, 256, 3, 2 * ACT)
        for _ in range(2):
            fwd_bwd(out, 256 + 7680, critic)
            fwd(out, 256, critic)
            for idx, (i, o) in enumerate(critic):
                out += [(256, i, o)] + ([(256, o, i)] if idx > 0 else [])
        fwd(out, 3 * 256, actor)
        fwd_bwd(out, 256, actor)
    elif kind == "iql":
        q, v, pi = mlp(OBS + ACT, 256, 2, 1), mlp(OBS, 256, 2, 1), mlp(OBS, 256, 2, ACT)
        fwd(out, 256, q)
        fwd(out, 256, q)
        fwd(out, 256, v)
        fwd_bwd(out, 256, v)
        fwd_bwd(out, 256, q)
        fwd_bwd(out, 256, q)
        fwd_bwd(out, 256, pi)
    else:
        fwd_bwd(out, 256, mlp(OBS, 256, 2, ACT))
    return out


def gemm_floor(kind, repeats):
    """torch.mm over `gemm_floor_shapes(kind)`, back to back: the GEMM rate this library
    reaches at the update's shapes."""
    shapes = gemm_floor_shapes(kind)
    ops = [(torch.randn(m, k), torch.randn(k, n)) for m, k, n in shapes]

    def run():
        for a, b in ops:
            torch.mm(a, b)
    r = bench_us(run, repeats)
    gflop = sum(2.0 * m * k * n for m, k, n in shapes) / 1e9
    return r, gflop, len(shapes)


def make_batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"s": torch.randn(BATCH, OBS, generator=g),
            "a": torch.rand(BATCH, ACT, generator=g) * 2 - 1,
            "r": torch.randn(BATCH, 1, generator=g),
            "d": (torch.rand(BATCH, 1, generator=g) < 0.01).float(),
            "s2": torch.randn(BATCH, OBS, generator=g)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--only", default="cql,iql,bc,floor")
    a = ap.parse_args()
    only = set(a.only.split(","))
    torch.set_num_threads(a.threads)
    try:
        from threadpoolctl import threadpool_limits
        threadpool_limits(a.threads)
    except ImportError:
        pass
    t = torch.get_num_threads()
    batch = make_batch()
    common = dict(obs_dim=OBS, act_dim=ACT, batch=BATCH, terminal_frac=float(batch["d"].mean()))
    if "cql" in only:
        torch.manual_seed(0)
        cql = Cql()
        pen_check = check_cql_penalty(copy.deepcopy(cql), batch)
        r = bench_us(lambda: cql.update(batch), a.repeats)
        emit("cql_update", t, r, **common, cql_n_actions=CQL_N_ACTIONS, cql_alpha=CQL_ALPHA,
             actor_params=n_params(cql.actor), critic_params=n_params(cql.q1, cql.q2),
             first_penalty_checked=pen_check, updates_run=cql.it,
             final_q_loss_finite=math.isfinite(cql.last["q_loss"].item()),
             final_alpha=cql.log_alpha().exp().item())
    if "iql" in only:
        torch.manual_seed(0)
        iql = Iql()
        r = bench_us(lambda: iql.update(batch), a.repeats)
        emit("iql_update", t, r, **common, iql_tau=IQL_TAU, beta=IQL_BETA,
             params=n_params(iql.vf, iql.qf, iql.actor),
             final_losses_finite=all(math.isfinite(v.item()) for v in iql.last.values()),
             final_actor_lr=iql.actor_opt.param_groups[0]["lr"])
    if "bc" in only:
        torch.manual_seed(0)
        bc = Bc()
        r = bench_us(lambda: bc.update(batch), a.repeats)
        emit("bc_update", t, r, **common, params=n_params(bc.actor), final_loss=bc.last.item())
    if "floor" in only:
        for kind in ("cql", "iql", "bc"):
            r, gflop, n = gemm_floor(kind, a.repeats)
            emit(f"{kind}_gemm_floor", t, r, gflop=gflop, gemms=n)
    info = bu.cpu_info() if bu is not None else {}
    print(json.dumps({"name": "meta", "torch": torch.__version__, "numpy": np.__version__,
                      "torch_threads": t, "cpu": info.get("model_name"), "unix_time": int(time.time()),
                      "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                      "torch_mkl": torch.backends.mkl.is_available(),
                      "load": os.getloadavg()}))


if __name__ == "__main__":
    main()
