//! Delayed-RL benchmarks, f32, one thread, as ratios against PyTorch / NumPy run side by side
//! (benches/python/bench_delayed_updates.py; results in benches/python/README-delayed.md):
//! - `bpql_update_delay25`: one `Bpql::learn` (β-critics on the true state, 17; actor on the
//!   augmented state, 17 + 6·25 = 167; critic, actor, α on the actor's log-probabilities,
//!   Polyak), BPQL's preset values (Adam 3e-4, log-std clamped to [−20, 2]), batch 256, 256-256;
//! - `adsac_learn_delay25`: one `AdSac::learn` at Δ = 25, Δτ = 0, policy_frequency 1 (critic,
//!   Polyak, one actor step chosen by a fair coin, both α steps on fresh samples);
//! - `adsac_fixed_update_delay25`: the same update with one fixed amount of work, composed of the
//!   same public parts `AdSac::learn` uses (its networks, `rl::common::sac`): critic, Polyak,
//!   the auxiliary AND the main actor step, both α steps — the PyTorch script's
//!   `adsac_update_delay25`;
//! - `gemm_floor_*`: every GEMM of those updates (forward and backward of each linear layer at
//!   these shapes, as our tape runs them) run back to back with faer: the matmul floor, its
//!   samples alternating with the update's so both see the same load; `gemm_m*`: each distinct
//!   shape on its own;
//! - `replay_sample_delay{5,25,128}`: `Replay::sample(256)` with views and true states from a
//!   1M-row buffer (episodes of 1000 rows), and the bytes it holds.
//!
//! Batches come from a replay with the real delay layout (`ViewLayout::Constant { obs_delay: 25,
//! action_delay: 0 }`, random rows), 16 of them rotating, as the PyTorch side pre-samples its own.
//!
//!     cargo bench -p delayrl-benches --bench delayed [-- --repeats 15 --only updates,shapes,replay]

use autograd::kernels::matmul::{MatOperand, gemm};
use autograd::{Graph, Tensor};
use delayrl_benches::{Stats, bench, repeats_arg, report, thread_cpu_ns};
use envs::Space;
use nn::heads::standard_normal;
use nn::optim::{Adam, AdamConfig};
use nn::{Init, LogStd, soft_update};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rl::algorithms::ad_sac::{AdSac, AdSacConfig};
use rl::algorithms::bpql::Bpql;
use rl::algorithms::sac::SacConfig;
use rl::common::sac::{actor_step, bellman_target, critic_step, fresh_log_prob};
use rl::learner::{Clock, UpdateContext};
use rl::replay::{ActionCoding, Batch, Columns, Replay, ReplayConfig, Row, ViewLayout};
use rl::trainer::EnvDims;
use serde_json::json;
use std::time::{Duration, Instant};

const STATE: usize = 17;
const ACT: usize = 6;
const DELAY: usize = 25;
const BATCH: usize = 256;
const HIDDEN: usize = 256;
const VIEW: usize = STATE + ACT * DELAY;

/// A replay of `episodes` episodes of `episode_len` random rows at constant delay `delay`.
fn filled_replay(
    delay: usize,
    episodes: usize,
    episode_len: usize,
    columns: Columns,
    rng: &mut Xoshiro256PlusPlus,
) -> Replay {
    let mut replay = Replay::new(ReplayConfig {
        capacity: episodes * episode_len,
        state_dim: STATE,
        action: ActionCoding::Continuous { dim: ACT },
        layout: ViewLayout::Constant {
            obs_delay: delay,
            action_delay: 0,
        },
        n_step: 1,
        n_step_uniform: false,
        gamma: 0.99,
        columns,
        prioritized: None,
        seed: 0,
    });
    let (mut s, mut s2, mut a) = (vec![0f32; STATE], vec![0f32; STATE], vec![0f32; ACT]);
    for _ in 0..episodes {
        let starts = (0..delay * ACT)
            .map(|_| rng.random_range(-1.0..1.0f32))
            .collect();
        replay.begin_episode(starts, false);
        for t in 0..episode_len {
            s.iter_mut()
                .chain(s2.iter_mut())
                .for_each(|v| *v = rng.random_range(-2.0..2.0f32));
            a.iter_mut()
                .for_each(|v| *v = rng.random_range(-1.0..1.0f32));
            replay.push(&Row {
                state: &s,
                action: &a,
                reward: rng.random_range(-1.0..1.0),
                next_state: &s2,
                terminated: t + 1 == episode_len && rng.random_bool(0.5),
                truncated: false,
                sampleable: true,
                delays: [0; 3],
                next_delays: [0; 3],
                features: &[],
                next_features: &[],
            });
        }
        replay.end_episode();
    }
    replay
}

fn dims() -> EnvDims {
    EnvDims {
        view_dim: VIEW,
        state_dim: STATE,
        space: Space::Box {
            low: vec![-1.0; ACT],
            high: vec![1.0; ACT],
        },
        name: "bench".into(),
        layout: ViewLayout::Constant {
            obs_delay: DELAY,
            action_delay: 0,
        },
    }
}

/// AD-SAC's update with one fixed amount of work, from the parts `AdSac::learn` is built of:
/// its critic target (as `AdSac::critic_target` writes it), critic step, Polyak, one
/// auxiliary and one main actor step, both α steps on fresh samples.
struct AdSacFixed {
    ad: AdSac,
    critic_opt: Adam,
    aux_actor_opt: Adam,
    actor_opt: Adam,
}

impl AdSacFixed {
    fn new(ad: AdSac) -> Self {
        let cfg = &ad.cfg;
        AdSacFixed {
            critic_opt: Adam::new(&ad.aux_critic, AdamConfig::lr(cfg.critic_lr)),
            aux_actor_opt: Adam::new(&ad.aux_actor, AdamConfig::lr(cfg.actor_lr)),
            actor_opt: Adam::new(&ad.actor, AdamConfig::lr(cfg.actor_lr)),
            ad,
        }
    }
    fn critic_target(&self, batch: &Batch, rng: &mut Xoshiro256PlusPlus) -> Tensor {
        let ad = &self.ad;
        let (b, a) = (batch.len(), ad.head.action_dim());
        let (alpha_tau, alpha) = (ad.aux_temperature.alpha(), ad.temperature.alpha());
        let mut g = Graph::inference();
        let aux_next = g.constant_ref(batch.next_aux_view());
        let next = g.constant_ref(batch.next_view());
        let (a_tau, logp_tau) =
            ad.aux_actor
                .sample(&mut g, &ad.head, aux_next, standard_normal([b, a], rng));
        let (a_delta, logp_delta) =
            ad.actor
                .sample(&mut g, &ad.head, next, standard_normal([b, a], rng));
        let q1_in = g.concat_last(&[aux_next, a_tau]);
        let q1 = ad.target_aux_critic.q1.forward(&mut g, q1_in);
        let q2_in = g.concat_last(&[aux_next, a_delta]);
        let q2 = ad.target_aux_critic.q2.forward(&mut g, q2_in);
        let e1 = g.mul_scalar(logp_tau, alpha_tau);
        let e2 = g.mul_scalar(logp_delta, alpha);
        let (v1, v2) = (g.sub(q1, e1), g.sub(q2, e2));
        let soft = g.minimum(v1, v2);
        let (r, d, disc) = (
            g.constant_ref(&batch.rewards),
            g.constant_ref(&batch.dones),
            g.constant_ref(&batch.discounts),
        );
        let y = bellman_target(&mut g, r, d, disc, soft);
        g.value(y).to_tensor()
    }
    fn update(&mut self, batch: &Batch, rng: &mut Xoshiro256PlusPlus) -> f32 {
        let (x, x_aux) = (batch.view(), batch.aux_view());
        let y = self.critic_target(batch, rng);
        let ad = &mut self.ad;
        let critic = critic_step(
            &mut ad.aux_critic,
            &mut self.critic_opt,
            x_aux,
            &batch.actions,
            &y,
            None,
        );
        soft_update(&mut ad.target_aux_critic, &ad.aux_critic, ad.cfg.tau);
        let alpha_tau = ad.aux_temperature.alpha();
        actor_step(
            &mut ad.aux_actor,
            &mut self.aux_actor_opt,
            &ad.aux_critic,
            &ad.head,
            x_aux,
            x_aux,
            alpha_tau,
            None,
            rng,
        );
        let alpha = ad.temperature.alpha();
        actor_step(
            &mut ad.actor,
            &mut self.actor_opt,
            &ad.aux_critic,
            &ad.head,
            x,
            x_aux,
            alpha,
            None,
            rng,
        );
        let lp_tau = fresh_log_prob(&ad.aux_actor, &ad.head, x_aux, rng);
        ad.aux_temperature.step(&lp_tau);
        let lp = fresh_log_prob(&ad.actor, &ad.head, x, rng);
        ad.temperature.step(&lp);
        critic.loss
    }
}

// --- the matmul floor ---------------------------------------------------------------------

/// C[m, n] = op(A)·op(B), row-major, as `autograd::kernels::matmul::gemm` takes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct Gemm {
    m: usize,
    k: usize,
    n: usize,
    ta: bool,
    tb: bool,
}

impl Gemm {
    fn flops(self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// One linear layer `[BATCH, din] -> [BATCH, dout]`: y = x·W; dX = dY·Wᵀ over the `dx` input
/// columns that need a gradient (0: none); dW = Xᵀ·dY when the weights train.
fn layer(out: &mut Vec<Gemm>, din: usize, dout: usize, dx: usize, dw: bool) {
    let b = BATCH;
    out.push(Gemm {
        m: b,
        k: din,
        n: dout,
        ta: false,
        tb: false,
    });
    if dx > 0 {
        out.push(Gemm {
            m: b,
            k: dout,
            n: dx,
            ta: false,
            tb: true,
        });
    }
    if dw {
        out.push(Gemm {
            m: din,
            k: b,
            n: dout,
            ta: true,
            tb: false,
        });
    }
}

/// The tanh-Gaussian actor: trunk din → 256 → 256, mean and log-std heads 256 → 6. Its input
/// is a constant, so the first layer takes no input gradient.
fn actor_gemms(out: &mut Vec<Gemm>, din: usize, train: bool) {
    let dx = if train { HIDDEN } else { 0 };
    layer(out, din, HIDDEN, 0, train);
    layer(out, HIDDEN, HIDDEN, dx, train);
    layer(out, HIDDEN, ACT, dx, train);
    layer(out, HIDDEN, ACT, dx, train);
}

#[derive(Clone, Copy, PartialEq)]
enum CriticUse {
    /// forward only (targets)
    Forward,
    /// the critic step: weight gradients, no input gradient at the constant input
    Train,
    /// the actor step as our tape runs it: frozen weights, only the action part of the
    /// first layer's input gradient (the critic input is a constant)
    Frozen,
}

/// One Q-network [din; a] → 256 → 256 → 1.
fn critic_gemms(out: &mut Vec<Gemm>, din: usize, how: CriticUse) {
    let (first_dx, rest_dx, dw) = match how {
        CriticUse::Forward => (0, 0, false),
        CriticUse::Train => (0, HIDDEN, true),
        CriticUse::Frozen => (ACT, HIDDEN, false),
    };
    layer(out, din + ACT, HIDDEN, first_dx, dw);
    layer(out, HIDDEN, HIDDEN, rest_dx, dw);
    layer(out, HIDDEN, 1, rest_dx, dw);
}

fn twin(out: &mut Vec<Gemm>, din: usize, how: CriticUse) {
    critic_gemms(out, din, how);
    critic_gemms(out, din, how);
}

/// BPQL's update: target (actor on x', target critics on s'), critic step on s, actor step
/// (actor on x, frozen critics on s); α reuses the actor's log-probabilities.
fn bpql_gemms() -> Vec<Gemm> {
    let mut g = Vec::new();
    actor_gemms(&mut g, VIEW, false);
    twin(&mut g, STATE, CriticUse::Forward);
    twin(&mut g, STATE, CriticUse::Train);
    actor_gemms(&mut g, VIEW, true);
    twin(&mut g, STATE, CriticUse::Frozen);
    g
}

/// AD-SAC's update at Δτ = 0: (common part, one auxiliary actor step, one main actor step).
/// Common: the target (both actors at the next views, Q̄1 and Q̄2 once each), the critic step,
/// the α steps' fresh samples of both actors.
fn adsac_gemms() -> (Vec<Gemm>, Vec<Gemm>, Vec<Gemm>) {
    let mut common = Vec::new();
    actor_gemms(&mut common, STATE, false);
    actor_gemms(&mut common, VIEW, false);
    twin(&mut common, STATE, CriticUse::Forward);
    twin(&mut common, STATE, CriticUse::Train);
    actor_gemms(&mut common, STATE, false);
    actor_gemms(&mut common, VIEW, false);
    let (mut aux, mut main) = (Vec::new(), Vec::new());
    actor_gemms(&mut aux, STATE, true);
    twin(&mut aux, STATE, CriticUse::Frozen);
    actor_gemms(&mut main, VIEW, true);
    twin(&mut main, STATE, CriticUse::Frozen);
    (common, aux, main)
}

/// Operands in [−1, 1) (no subnormals), from a small LCG.
fn operand(n: usize, seed: &mut u32) -> Vec<f32> {
    (0..n)
        .map(|_| {
            *seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (*seed >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        })
        .collect()
}

/// Operands and output of one GEMM shape.
struct GemmBufs {
    s: Gemm,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl GemmBufs {
    fn new(s: Gemm, seed: &mut u32) -> Self {
        GemmBufs {
            s,
            a: operand(s.m * s.k, seed),
            b: operand(s.k * s.n, seed),
            c: vec![0f32; s.m * s.n],
        }
    }
    fn run(&mut self) {
        let s = self.s;
        let (ar, ac) = if s.ta { (s.k, s.m) } else { (s.m, s.k) };
        let (br, bc) = if s.tb { (s.n, s.k) } else { (s.k, s.n) };
        gemm(
            &mut self.c,
            false,
            MatOperand::new(&self.a, ar, ac, s.ta),
            MatOperand::new(&self.b, br, bc, s.tb),
            1.0,
        );
        std::hint::black_box(&self.c);
    }
}

/// Every GEMM of an update, run back to back with faer (one operand set per distinct shape):
/// the update's matmul floor. `alternatives` (AD-SAC's coin): each pass adds the next one in
/// turn, so the mean over passes is the expected work.
struct GemmPass {
    bufs: Vec<GemmBufs>,
    common: Vec<usize>,
    alternatives: Vec<Vec<usize>>,
    turn: usize,
    flops: f64,
}

impl GemmPass {
    fn new(common: &[Gemm], alternatives: &[&[Gemm]]) -> Self {
        let mut seed = 1u32;
        let mut bufs: Vec<GemmBufs> = Vec::new();
        let mut index = |g: &Gemm, bufs: &mut Vec<GemmBufs>| {
            bufs.iter().position(|b| b.s == *g).unwrap_or_else(|| {
                bufs.push(GemmBufs::new(*g, &mut seed));
                bufs.len() - 1
            })
        };
        let common_ix = common.iter().map(|g| index(g, &mut bufs)).collect();
        let alt_ix = alternatives
            .iter()
            .map(|l| l.iter().map(|g| index(g, &mut bufs)).collect())
            .collect();
        let fl = |l: &[Gemm]| l.iter().map(|g| g.flops()).sum::<f64>();
        let alt_flops = if alternatives.is_empty() {
            0.0
        } else {
            alternatives.iter().map(|l| fl(l)).sum::<f64>() / alternatives.len() as f64
        };
        GemmPass {
            bufs,
            common: common_ix,
            alternatives: alt_ix,
            turn: 0,
            flops: fl(common) + alt_flops,
        }
    }
    fn gemms(&self) -> f64 {
        let alt = if self.alternatives.is_empty() {
            0.0
        } else {
            self.alternatives.iter().map(|l| l.len()).sum::<usize>() as f64
                / self.alternatives.len() as f64
        };
        self.common.len() as f64 + alt
    }
    fn run(&mut self) {
        for &i in &self.common {
            self.bufs[i].run();
        }
        if !self.alternatives.is_empty() {
            self.turn = (self.turn + 1) % self.alternatives.len();
            for &i in &self.alternatives[self.turn] {
                self.bufs[i].run();
            }
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `bench` for two callables at once, their samples alternating (A, B, A, B, …) so that both
/// see the same load: the update and its GEMM floor.
fn bench_ab(
    names: [&str; 2],
    repeats: usize,
    sample_s: f64,
    mut a: impl FnMut(),
    mut b: impl FnMut(),
) -> [Stats; 2] {
    let mut inner = [0usize; 2];
    for (i, f) in [&mut a as &mut dyn FnMut(), &mut b].into_iter().enumerate() {
        let warm = Instant::now();
        let mut calls = 0usize;
        while calls < 3 || warm.elapsed() < Duration::from_millis(500) {
            f();
            calls += 1;
        }
        let per_call = warm.elapsed().as_secs_f64() / calls as f64;
        inner[i] = ((sample_s / per_call).ceil() as usize).max(1);
    }
    let mut wall = [Vec::new(), Vec::new()];
    let mut cpu = [Vec::new(), Vec::new()];
    for _ in 0..repeats {
        for (i, f) in [&mut a as &mut dyn FnMut(), &mut b].into_iter().enumerate() {
            let c0 = thread_cpu_ns();
            let t0 = Instant::now();
            for _ in 0..inner[i] {
                f();
            }
            wall[i].push(t0.elapsed().as_secs_f64() / inner[i] as f64 * 1e6);
            if let (Some(x), Some(y)) = (c0, thread_cpu_ns()) {
                cpu[i].push((y - x) as f64 / 1e3 / inner[i] as f64);
            }
        }
    }
    [0, 1].map(|i| {
        let (w, c) = (&mut wall[i], &mut cpu[i]);
        Stats {
            name: names[i].to_string(),
            min_us: w.iter().cloned().fold(f64::INFINITY, f64::min),
            max_us: w.iter().cloned().fold(0.0, f64::max),
            median_us: median(w),
            cpu_median_us: (!c.is_empty()).then(|| median(c)),
            samples: repeats,
            calls_per_sample: inner[i],
        }
    })
}

/// Reports an update and its floor, measured alternately.
fn report_with_floor(update: &Stats, floor: &Stats, pass: &GemmPass, extra: &serde_json::Value) {
    report(update, extra.clone());
    report(
        floor,
        json!({"workload": update.name, "gemms": pass.gemms(), "gflop": pass.flops / 1e9,
               "gflops_at_median": pass.flops / floor.median_us / 1e3,
               "update_over_floor_median": update.median_us / floor.median_us,
               "update_over_floor_min": update.min_us / floor.min_us}),
    );
}

/// Each distinct GEMM shape of the updates on its own (µs, GFLOP/s): which shapes are slow.
fn gemm_shapes(repeats: usize) {
    let (common, aux, main) = adsac_gemms();
    let mut shapes: Vec<Gemm> = bpql_gemms()
        .into_iter()
        .chain(common)
        .chain(aux)
        .chain(main)
        .collect();
    shapes.sort();
    shapes.dedup();
    let mut seed = 1u32;
    for s in shapes {
        let mut g = GemmBufs::new(s, &mut seed);
        let st = bench(
            &format!(
                "gemm_m{}_k{}_n{}{}{}",
                s.m,
                s.k,
                s.n,
                if s.ta { "_ta" } else { "" },
                if s.tb { "_tb" } else { "" }
            ),
            repeats,
            0.02,
            || g.run(),
        );
        report(
            &st,
            json!({"m": s.m, "k": s.k, "n": s.n, "ta": s.ta, "tb": s.tb,
                   "gflops_at_median": s.flops() / st.median_us / 1e3}),
        );
    }
}

fn main() {
    let repeats = repeats_arg();
    let args: Vec<String> = std::env::args().collect();
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .map_or("updates,shapes,replay".to_string(), |s| s.clone());
    let on = |what: &str| only.split(',').any(|w| w == what);
    let ctx = UpdateContext {
        clock: Clock::default(),
        update: 0,
    };
    if on("updates") {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let cols = Columns {
            view: true,
            state: true,
            aux_view: Some(0),
            ..Columns::default()
        };
        let mut replay = filled_replay(DELAY, 16, 1000, cols, &mut rng);
        let data: Vec<Batch> = (0..16).map(|_| replay.sample(BATCH, &mut rng)).collect();
        assert_eq!(data[0].view().dims(), [BATCH, VIEW]);
        assert_eq!(data[0].state().dims(), [BATCH, STATE]);
        assert_eq!(data[0].aux_view().dims(), [BATCH, STATE]);
        let extra = json!({"state_dim": STATE, "view_dim": VIEW, "batch": BATCH, "hidden": [HIDDEN, HIDDEN]});
        let (common, aux, main) = adsac_gemms();

        // BPQL's preset (rl/presets/bpql/default.toml)
        let cfg = SacConfig {
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            policy_frequency: 1,
            log_std: LogStd::BPQL,
            init: Init::Orthogonal { gain: 1.0 },
            ..SacConfig::default()
        };
        let mut bpql = Bpql::for_env(&dims(), cfg, 0).unwrap();
        let mut pass = GemmPass::new(&bpql_gemms(), &[]);
        let mut k = 0;
        let [u, f] = bench_ab(
            ["bpql_update_delay25", "gemm_floor_bpql_update_delay25"],
            repeats,
            0.3,
            || {
                k = (k + 1) % data.len();
                std::hint::black_box(bpql.learn(&data[k], &mut rng));
            },
            || pass.run(),
        );
        report_with_floor(&u, &f, &pass, &extra);

        let cfg = AdSacConfig {
            policy_frequency: 1,
            ..AdSacConfig::default()
        };
        let mut ad = AdSac::for_env(&dims(), cfg.clone(), 0).unwrap();
        let mut pass = GemmPass::new(&common, &[&aux, &main]);
        let [u, f] = bench_ab(
            ["adsac_learn_delay25", "gemm_floor_adsac_learn_delay25"],
            repeats,
            0.3,
            || {
                k = (k + 1) % data.len();
                std::hint::black_box(ad.learn(&data[k], ctx, &mut rng));
            },
            || pass.run(),
        );
        report_with_floor(&u, &f, &pass, &extra);

        let mut fixed = AdSacFixed::new(AdSac::for_env(&dims(), cfg, 0).unwrap());
        let all: Vec<Gemm> = common.iter().chain(&aux).chain(&main).copied().collect();
        let mut pass = GemmPass::new(&all, &[]);
        let [u, f] = bench_ab(
            [
                "adsac_fixed_update_delay25",
                "gemm_floor_adsac_fixed_update_delay25",
            ],
            repeats,
            0.3,
            || {
                k = (k + 1) % data.len();
                std::hint::black_box(fixed.update(&data[k], &mut rng));
            },
            || pass.run(),
        );
        report_with_floor(&u, &f, &pass, &extra);
    }
    if on("shapes") {
        gemm_shapes(repeats);
    }
    if on("replay") {
        for delay in [5, 25, 128] {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(delay as u64);
            let cols = Columns {
                view: true,
                state: true,
                ..Columns::default()
            };
            let mut replay = filled_replay(delay, 1000, 1000, cols, &mut rng);
            let rows = replay.len();
            let per_row = replay.bytes_per_row();
            let total = per_row * rows + replay.episode_bytes();
            let b = replay.sample(BATCH, &mut rng);
            assert_eq!(b.view().dims(), [BATCH, STATE + ACT * delay]);
            let s = bench(&format!("replay_sample_delay{delay}"), repeats, 0.2, || {
                std::hint::black_box(replay.sample(BATCH, &mut rng));
            });
            report(
                &s,
                json!({"delay": delay, "rows": rows, "batch": BATCH, "bytes_per_row": per_row,
                       "episode_bytes": replay.episode_bytes(), "total_bytes": total}),
            );
        }
    }
}
