"""PyTorch side of a SUNRISE-SAC benchmark: one ensemble update, one plain SAC update, one UCB action.

    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 python benches/python/bench_sunrise_update.py \
        [--only update,sac,ucb] [--repeats 15]

SUNRISE: Lee, Laskin, Srinivas, Abbeel 2021, "SUNRISE: A Simple Unified Framework for Ensemble
Learning in Deep RL". Reference: github.com/pokaxpoka/sunrise @ 56d8730 (rlkit fork, PyTorch 0.4.1),
OpenAIGym_SAC/rlkit/torch/sac/neurips20_sac_ensemble.py (trainer), rlkit/samplers/rollout_functions.py
(UCB), examples/sunrise.py (settings: feedback_type 1, temperature_act 0, expl_gamma 0). The code
below is written from scratch in the same structure: a Python loop over members, each with its own
nn.Modules and optimisers.

Shapes and settings (all workloads): float32, one thread, batch 256, Hopper shapes (obs 11, act 3),
N = 5 members, rlkit's networks: critic FlattenMlp cat(s, a) -> 256 -> 256 -> 1, ReLU; actor
TanhGaussianPolicy s -> 256 -> 256 -> mean / log-std heads, log-std clamped to [-20, 2], rsample
z = mean + std * N(0, 1).sample(), a = tanh z, log pi = sum(Normal.log_prob(z) - log(1 - a^2 + 1e-6));
rlkit's init (hidden weights U(+-1/sqrt(size[0])), i.e. the *output* width, biases 0.1, last layers
U(+-3e-3) critic / U(+-1e-3) actor heads); target critics are separately initialised networks, as
in the reference (not copies); Adam 3e-4 for actor, critics and log alpha (log alpha starts at 0);
gamma 0.99, tau 5e-3, reward scale 1, target entropy -3, Polyak every update with rlkit's
per-parameter `t.data.copy_(t.data * (1 - tau) + p.data * tau)`.

  sunrise_sac_update_n5  one call of the reference's train_from_torch with N = 5, T = 20.
                          Batch: s, a, r [256, 1], d [256, 1] (1 % terminal), s', and a [256, 5]
                          0/1 bootstrap mask (Bernoulli 0.5 per member, an all-zero row gets one
                          random member set, as the rollout draws it).
                          1. Corrective feedback, two separate no-grad passes before any member is
                             updated: (a) at s, each member i samples a_i ~ pi_i(s) (rsample with
                             log-prob) and the 2N ONLINE critics give Q_{i,1}(s, a_i), Q_{i,2}(s,
                             a_i); (b) at s', fresh a'_i ~ pi_i(s') (not the actions used in the
                             backup below) and the 2N TARGET critics give Qbar_{i,k}(s', a'_i).
                             Each pass: mean over the 2N values, sigma = sqrt(sum (Q - mean)^2 /
                             2N), the POPULATION std (no torch.std; unbiased=False), [256, 1],
                             shared by all members (feedback_type 1).
                          2. For each member i, in the reference's order: pi_i(s) forward with
                             graph; alpha step on sum_b m_bi (-log alpha_i (log pi + H)) /
                             (sum_b m_bi + 1); alpha_i = exp(log alpha_i) (after that step, not
                             detached); policy loss sum_b m_bi w^act_b (alpha_i log pi -
                             min(Q_i1, Q_i2)(s, a~) - 0 * sigma^act) / (sum_b m_bi + 1) with
                             w^act = sigmoid(-sigma^act * 0) + 0.5 = 1 (computed, as the
                             reference does, though temperature_act = expl_gamma = 0 make pass (a)
                             dead work); Q_i1(s, a), Q_i2(s, a); a'' ~ pi_i(s') with graph
                             (rlkit does not use no_grad here); y = r + gamma (1 - d)
                             (min(Qbar_i1, Qbar_i2)(s', a'') - alpha_i log pi(a''|s')), detached;
                             w = sigmoid(-sigma * 20) + 0.5 in [0.5, 1]; critic losses
                             sum_b m_bi w_b (Q_ik - y)^2 / (sum_b m_bi + 1); then the actor, qf1
                             and qf2 backward + Adam steps, and Polyak of both target critics;
                             the reference's per-call logging sums (tot_* += x / N, two .item()).
                          Step order: the reference steps qf1, qf2, then the policy, whose
                          backward then runs through critics the qf steps modified in place; that
                          worked under PyTorch 0.4.1 (optimisers wrote p.data) and raises "modified
                          by an inplace operation" in PyTorch >= 1.5. We step the policy first (the
                          order of today's rlkit); the work is the same: the policy backward still
                          computes the critics' weight gradients, zeroed before their own step.
  sac_update_rlkit       one rlkit SACTrainer.train_from_torch (this fork's sac.py): pi(s) with
                          graph, alpha step on mean(-log alpha (log pi + H)), alpha = exp(log alpha),
                          policy loss mean(alpha log pi - min Q(s, a~)), Q(s, a), a'' ~ pi(s') with
                          graph, y = r + gamma (1 - d) (min Qbar(s', a'') - alpha log pi''), MSE
                          losses (mean), then policy, qf1, qf2 steps (policy first, as above),
                          Polyak every step. No logging (rlkit only logs once per epoch). Same
                          networks: the PyTorch-side ratio N-member / single-agent.
  sunrise_ucb_act_n5     one exploration step's action for one observation (float64 NumPy, as the
                          env gives it), ensemble_ucb_rollout + get_ucb_std as written: for each
                          member i, pi_i.get_action(o) via rlkit's eval_np (torch.from_numpy(o[None])
                          .float(), a stochastic rsample WITH autograd on, all four tensor outputs
                          converted back to NumPy), then a score from all 2N = 10 online critics at
                          (s, a_i) under no_grad, each a batch-1 forward: mean + lambda * population
                          std (lambda = 10; its value changes no work); the first member with a
                          strictly larger score wins. So 5 actor forwards and 5 x 10 = 50 batch-1
                          critic forwards per env step; the candidates are not batched.

Not timed: rlkit's per-call NumPy -> torch batch conversion (np_to_pytorch_batch), the replay draw
and the per-epoch statistics; batches are pre-sampled torch tensors (16 rotating) as
../shared/baselines/bench_sac_update.py does. Timing: ../shared/baselines/benchutil.py (warm-up,
~0.2 s samples, median/min, the main thread's CPU time and other processes' load per sample) when
it is found, else the same method inline. Prints one JSON line per workload, times in µs per call.
"""
import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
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
from torch.distributions import Normal  # noqa: E402

_BASELINES = Path(__file__).resolve().parents[3] / "shared" / "baselines"
sys.path.insert(0, str(_BASELINES))
try:
    import benchutil as bu  # noqa: E402
except ImportError:  # run outside the project's layout: the same method, without the load probe
    bu = None

OBS, ACT, BATCH, HIDDEN, N_ENSEMBLE = 11, 3, 256, 256, 5
LR, GAMMA, TAU, REWARD_SCALE = 3e-4, 0.99, 5e-3, 1.0
TARGET_ENTROPY = -float(ACT)
TEMPERATURE = 20.0  # T of the critic weight
TEMPERATURE_ACT = 0.0  # examples/sunrise.py: the actor weight is sigmoid(0) + 0.5 = 1
EXPL_GAMMA = 0.0  # examples/sunrise.py: no std bonus in the actor loss
UCB_LAMBDA = 10.0
BER_MEAN = 0.5
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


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


# --- networks, rlkit style -----------------------------------------------------------------
def rlkit_hidden_init(w):
    """rlkit's fanin_init: the bound uses size[0] of the [out, in] weight, i.e. the output width."""
    bound = 1.0 / math.sqrt(w.size(0))
    with torch.no_grad():
        w.uniform_(-bound, bound)


class MlpTrunk(nn.Module):
    """in -> 256 -> 256, ReLU, rlkit's init; `last` output layer with U(+-init_w)."""

    def __init__(self, in_dim, out_dim, init_w):
        super().__init__()
        self.fcs = nn.ModuleList()
        d = in_dim
        for _ in range(2):
            fc = nn.Linear(d, HIDDEN)
            rlkit_hidden_init(fc.weight)
            nn.init.constant_(fc.bias, 0.1)
            self.fcs.append(fc)
            d = HIDDEN
        self.last_fc = nn.Linear(d, out_dim)
        nn.init.uniform_(self.last_fc.weight, -init_w, init_w)
        nn.init.uniform_(self.last_fc.bias, -init_w, init_w)

    def hidden(self, x):
        for fc in self.fcs:
            x = F.relu(fc(x))
        return x


class Critic(MlpTrunk):
    """Q(s, a) = cat(s, a) -> 256 -> 256 -> 1."""

    def __init__(self):
        super().__init__(OBS + ACT, 1, 3e-3)

    def forward(self, s, a):
        return self.last_fc(self.hidden(torch.cat((s, a), dim=1)))


class TanhGaussianActor(MlpTrunk):
    """s -> 256 -> 256 -> (mean, log std clamped to [-20, 2]); returns rlkit's 8-tuple."""

    def __init__(self):
        super().__init__(OBS, ACT, 1e-3)
        self.last_fc_log_std = nn.Linear(HIDDEN, ACT)
        nn.init.uniform_(self.last_fc_log_std.weight, -1e-3, 1e-3)
        nn.init.uniform_(self.last_fc_log_std.bias, -1e-3, 1e-3)

    def forward(self, s, deterministic=False, return_log_prob=False):
        h = self.hidden(s)
        mean = self.last_fc(h)
        log_std = torch.clamp(self.last_fc_log_std(h), LOG_STD_MIN, LOG_STD_MAX)
        std = torch.exp(log_std)
        log_prob = pre_tanh = None
        if deterministic:
            action = torch.tanh(mean)
        else:
            normal = Normal(mean, std)  # rlkit's TanhNormal holds one
            eps = Normal(torch.zeros(mean.size()), torch.ones(std.size())).sample()
            pre_tanh = mean + std * eps
            pre_tanh.requires_grad_()
            action = torch.tanh(pre_tanh)
            if return_log_prob:
                log_prob = (normal.log_prob(pre_tanh) - torch.log(1 - action * action + 1e-6)).sum(dim=1, keepdim=True)
        return action, mean, log_std, log_prob, None, std, None, pre_tanh


def soft_update(source, target, tau):
    for tp, p in zip(target.parameters(), source.parameters()):
        tp.data.copy_(tp.data * (1.0 - tau) + p.data * tau)


class Agent:
    """One SAC agent: actor, twin critics, twin (separately initialised) targets, log alpha, 4 Adams."""

    def __init__(self):
        self.policy = TanhGaussianActor()
        self.qf1, self.qf2 = Critic(), Critic()
        self.target_qf1, self.target_qf2 = Critic(), Critic()
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=LR)
        self.policy_opt = torch.optim.Adam(self.policy.parameters(), lr=LR)
        self.qf1_opt = torch.optim.Adam(self.qf1.parameters(), lr=LR)
        self.qf2_opt = torch.optim.Adam(self.qf2.parameters(), lr=LR)


def step(opt, loss):
    opt.zero_grad()
    loss.backward()
    opt.step()


# --- SUNRISE-SAC ---------------------------------------------------------------------------
class SunriseSac:
    def __init__(self, n=N_ENSEMBLE):
        self.n = n
        self.members = [Agent() for _ in range(n)]
        self.last = {}

    def corrective_feedback(self, obs, use_target):
        """Population std over the 2N critics, each member's pair at that member's fresh action."""
        qs, mean_q = [], None
        for m in self.members:
            with torch.no_grad():
                a, *_ = m.policy(obs, return_log_prob=True)
                c1, c2 = (m.target_qf1, m.target_qf2) if use_target else (m.qf1, m.qf2)
                q1, q2 = c1(obs, a), c2(obs, a)
                qs += [q1, q2]
                term = 0.5 * (q1 + q2) / self.n
                mean_q = term if mean_q is None else mean_q + term
        var_q = None
        for q in qs:
            d2 = (q.detach() - mean_q) ** 2
            var_q = d2 if var_q is None else var_q + d2
        return torch.sqrt(var_q / len(qs)).detach()

    def update(self, b):
        obs, actions, rewards, terminals, next_obs, masks = b["s"], b["a"], b["r"], b["d"], b["s2"], b["mask"]
        std_actor = self.corrective_feedback(obs, use_target=False)
        std_critic = self.corrective_feedback(next_obs, use_target=True)
        inv_n = 1.0 / self.n
        tot = dict(qf1_loss=0, qf2_loss=0, q1_pred=0, q2_pred=0, q_target=0, log_pi=0, mean=0, log_std=0,
                   alpha=0.0, alpha_loss=0.0, policy_loss=0)
        for i, m in enumerate(self.members):
            mask = masks[:, i].reshape(-1, 1)
            denom = mask.sum() + 1
            # policy and alpha losses
            new_a, p_mean, p_log_std, log_pi, *_ = m.policy(obs, return_log_prob=True)
            alpha_loss = (-(m.log_alpha * (log_pi + TARGET_ENTROPY).detach()) * mask).sum() / (mask.sum() + 1)
            step(m.alpha_opt, alpha_loss)
            alpha = m.log_alpha.exp()
            q_new = torch.min(m.qf1(obs, new_a), m.qf2(obs, new_a))
            w_actor = torch.sigmoid(-std_actor * TEMPERATURE_ACT) + 0.5
            policy_loss = ((alpha * log_pi - q_new - EXPL_GAMMA * std_actor) * mask * w_actor.detach()).sum() / denom
            # critic losses, weighted Bellman backup
            q1_pred, q2_pred = m.qf1(obs, actions), m.qf2(obs, actions)
            next_a, _, _, next_log_pi, *_ = m.policy(next_obs, return_log_prob=True)
            target_q = torch.min(m.target_qf1(next_obs, next_a), m.target_qf2(next_obs, next_a)) - alpha * next_log_pi
            w_critic = torch.sigmoid(-std_critic * TEMPERATURE) + 0.5
            q_target = REWARD_SCALE * rewards + (1.0 - terminals) * GAMMA * target_q
            y = q_target.detach()
            qf1_loss = (F.mse_loss(q1_pred, y, reduction="none") * mask * w_critic.detach()).sum() / (mask.sum() + 1)
            qf2_loss = (F.mse_loss(q2_pred, y, reduction="none") * mask * w_critic.detach()).sum() / (mask.sum() + 1)
            # steps: policy first (see the docstring), then the critics; Polyak every update
            step(m.policy_opt, policy_loss)
            step(m.qf1_opt, qf1_loss)
            step(m.qf2_opt, qf2_loss)
            soft_update(m.qf1, m.target_qf1, TAU)
            soft_update(m.qf2, m.target_qf2, TAU)
            # the reference's per-call logging sums
            tot["qf1_loss"] = tot["qf1_loss"] + qf1_loss * inv_n
            tot["qf2_loss"] = tot["qf2_loss"] + qf2_loss * inv_n
            tot["q1_pred"] = tot["q1_pred"] + q1_pred * inv_n
            tot["q2_pred"] = tot["q2_pred"] + q2_pred * inv_n
            tot["q_target"] = tot["q_target"] + q_target * inv_n
            tot["log_pi"] = tot["log_pi"] + log_pi * inv_n
            tot["mean"] = tot["mean"] + p_mean * inv_n
            tot["log_std"] = tot["log_std"] + p_log_std * inv_n
            tot["alpha"] += alpha.item() * inv_n
            tot["alpha_loss"] += alpha_loss.item()
            tot["policy_loss"] = (log_pi - q_new).mean() * inv_n
        self.last = {"qf1_loss": tot["qf1_loss"].item(), "alpha": tot["alpha"],
                     "w_min": float(w_critic.min()), "w_max": float(w_critic.max()),
                     "sigma_median": float(std_critic.median())}

    # -- UCB exploration, one observation ---------------------------------------------------
    @staticmethod
    def get_action_np(policy, o):
        """rlkit's TanhGaussianPolicy.get_action -> eval_np: autograd on, every output to NumPy."""
        out = policy(torch.from_numpy(o[None]).float())
        out = tuple(x.to("cpu").detach().numpy() if isinstance(x, torch.Tensor) else x for x in out)
        return out[0][0, :], {}

    def ucb_score(self, o, a, lam):
        s = torch.from_numpy(o).float().reshape(1, -1)
        a = torch.from_numpy(a).float().reshape(1, -1)
        qs, mean_q = [], None
        for m in self.members:
            with torch.no_grad():
                q1, q2 = m.qf1(s, a), m.qf2(s, a)
                qs += [q1, q2]
                term = 0.5 * (q1 + q2) / self.n
                mean_q = term if mean_q is None else mean_q + term
        var_q = None
        for q in qs:
            d2 = (q.detach() - mean_q) ** 2
            var_q = d2 if var_q is None else var_q + d2
        return mean_q + lam * torch.sqrt(var_q / len(qs)).detach()

    def ucb_act(self, o, lam=UCB_LAMBDA):
        a_max = ucb_max = None
        for i, m in enumerate(self.members):
            a, _info = self.get_action_np(m.policy, o)
            score = self.ucb_score(o, a, lam)
            if i == 0 or score > ucb_max:
                a_max, ucb_max = a, score
        return a_max


# --- plain SAC, rlkit's SACTrainer -----------------------------------------------------------
class RlkitSac(Agent):
    def update(self, b):
        obs, actions, rewards, terminals, next_obs = b["s"], b["a"], b["r"], b["d"], b["s2"]
        new_a, _, _, log_pi, *_ = self.policy(obs, return_log_prob=True)
        alpha_loss = -(self.log_alpha * (log_pi + TARGET_ENTROPY).detach()).mean()
        step(self.alpha_opt, alpha_loss)
        alpha = self.log_alpha.exp()
        q_new = torch.min(self.qf1(obs, new_a), self.qf2(obs, new_a))
        policy_loss = (alpha * log_pi - q_new).mean()
        q1_pred, q2_pred = self.qf1(obs, actions), self.qf2(obs, actions)
        next_a, _, _, next_log_pi, *_ = self.policy(next_obs, return_log_prob=True)
        target_q = torch.min(self.target_qf1(next_obs, next_a), self.target_qf2(next_obs, next_a)) - alpha * next_log_pi
        y = (REWARD_SCALE * rewards + (1.0 - terminals) * GAMMA * target_q).detach()
        qf1_loss, qf2_loss = F.mse_loss(q1_pred, y), F.mse_loss(q2_pred, y)
        step(self.policy_opt, policy_loss)
        step(self.qf1_opt, qf1_loss)
        step(self.qf2_opt, qf2_loss)
        soft_update(self.qf1, self.target_qf1, TAU)
        soft_update(self.qf2, self.target_qf2, TAU)
        self.last_q_loss = qf1_loss


def bootstrap_masks(rows, n, g):
    """Bernoulli(0.5) per member; an all-zero row gets one uniformly drawn member set to 1."""
    m = torch.bernoulli(torch.full((rows, n), BER_MEAN), generator=g)
    empty = m.sum(1) == 0
    if empty.any():
        idx = torch.randint(0, n, (int(empty.sum()),), generator=g)
        m[empty.nonzero().view(-1), idx] = 1.0
    return m


def make_batches(n=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(n):
        out.append({"s": torch.randn(BATCH, OBS, generator=g),
                    "a": torch.rand(BATCH, ACT, generator=g) * 2 - 1,
                    "r": torch.randn(BATCH, 1, generator=g),
                    "d": (torch.rand(BATCH, 1, generator=g) < 0.01).float(),
                    "s2": torch.randn(BATCH, OBS, generator=g),
                    "mask": bootstrap_masks(BATCH, N_ENSEMBLE, g)})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--only", default="update,sac,ucb")
    a = ap.parse_args()
    only = set(a.only.split(","))
    torch.set_num_threads(a.threads)
    try:
        from threadpoolctl import threadpool_limits
        threadpool_limits(a.threads)
    except ImportError:
        pass
    t = torch.get_num_threads()
    batches = make_batches()
    assert all(float(b["mask"].sum(1).min()) >= 1 for b in batches)
    k = [0]

    def nxt():
        k[0] = (k[0] + 1) % len(batches)
        return batches[k[0]]

    results = {}
    if "update" in only:
        torch.manual_seed(0)
        sr = SunriseSac()
        r = bench_us(lambda: sr.update(nxt()), a.repeats)
        results["sunrise"] = r["median_us"]
        emit("sunrise_sac_update_n5", t, r, n_ensemble=N_ENSEMBLE, obs_dim=OBS, act_dim=ACT, batch=BATCH,
             temperature=TEMPERATURE, mask_mean=float(torch.stack([b["mask"] for b in batches]).mean()),
             final_qf1_loss_finite=math.isfinite(sr.last["qf1_loss"]), final_mean_alpha=sr.last["alpha"],
             final_weight_range=[sr.last["w_min"], sr.last["w_max"]], final_sigma_median=sr.last["sigma_median"])
    if "sac" in only:
        torch.manual_seed(0)
        sac = RlkitSac()
        r = bench_us(lambda: sac.update(nxt()), a.repeats)
        results["sac"] = r["median_us"]
        extra = {}
        if "sunrise" in results:
            extra["sunrise_over_sac_median"] = results["sunrise"] / results["sac"]
        emit("sac_update_rlkit", t, r, obs_dim=OBS, act_dim=ACT, batch=BATCH,
             final_q_loss_finite=math.isfinite(sac.last_q_loss.item()), alpha=sac.log_alpha.exp().item(), **extra)
    if "ucb" in only:
        torch.manual_seed(0)
        sr = SunriseSac()
        rng = np.random.default_rng(1)
        obs = [rng.standard_normal(OBS) for _ in range(16)]  # float64, as the env returns it
        j = [0]

        def act():
            j[0] = (j[0] + 1) % len(obs)
            return sr.ucb_act(obs[j[0]])

        a0 = act()
        assert a0.shape == (ACT,) and np.all(np.abs(a0) <= 1)
        emit("sunrise_ucb_act_n5", t, bench_us(act, a.repeats), n_ensemble=N_ENSEMBLE, obs_dim=OBS, act_dim=ACT,
             ucb_lambda=UCB_LAMBDA, actor_forwards=N_ENSEMBLE, critic_forwards=N_ENSEMBLE * 2 * N_ENSEMBLE)
    info = bu.cpu_info() if bu is not None else {}
    print(json.dumps({"name": "meta", "torch": torch.__version__, "numpy": np.__version__,
                      "torch_threads": t, "cpu": info.get("model_name"), "unix_time": int(time.time()),
                      "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                      "torch_mkl": torch.backends.mkl.is_available(),
                      "load": os.getloadavg()}))


if __name__ == "__main__":
    main()
