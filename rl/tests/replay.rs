//! The replay against independent computations: rows built from hindsight against an
//! undelayed run of the same env and actions, views against what the agent saw, n-step
//! returns against brute force, eviction, prioritised sampling against exact probabilities,
//! and the checkpoint round trip.

use std::path::Path;

use envs::{Action, AgentView, EnvSpec};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rl::RlError;
use rl::learner::{Clock, Learner, Mode, OffPolicyLearner, Policy, UpdateContext, episode_seed};
use rl::replay::{
    ActionCoding, Batch, Columns, Priority, Replay, ReplayConfig, Row, SumTree, ViewLayout,
};
use rl::trainer::{OffPolicyConfig, Trainer};

/// A learner that acts at random and records every view it was given and every action it
/// took; it never updates.
struct Probe {
    coding: ActionCoding,
    space: envs::Space,
    columns: Columns,
    seen: Vec<(AgentView, Action)>,
}

impl Policy for Probe {
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, rng: &mut Xoshiro256PlusPlus) -> Action {
        let a = self.space.sample(rng);
        self.seen.push((view.clone(), a.clone()));
        a
    }
}

impl OffPolicyLearner for Probe {
    fn columns(&self) -> Columns {
        self.columns
    }
    fn action_coding(&self) -> ActionCoding {
        self.coding
    }
    fn gamma(&self) -> f64 {
        0.9
    }
    fn batch_size(&self) -> usize {
        usize::MAX
    }
    fn learn(&mut self, _: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        unreachable!("the probe never has a full batch")
    }
    fn save(&self, _: &Path) -> Result<(), RlError> {
        Ok(())
    }
    fn load(&mut self, _: &Path) -> Result<(), RlError> {
        Ok(())
    }
}

fn encode(a: &Action, space: &envs::Space) -> Vec<f32> {
    match (a, space) {
        (Action::Discrete(i), envs::Space::Discrete(n)) => {
            (0..*n).map(|k| if k == *i { 1.0 } else { 0.0 }).collect()
        }
        (a, _) => a.to_f64().iter().map(|&v| v as f32).collect(),
    }
}

/// One training run of the probe: the trainer's replay and what the agent saw.
fn probe_run(
    spec: &str,
    steps: u64,
    n_step: usize,
    tau: Option<usize>,
) -> (Trainer<Probe>, Vec<(AgentView, Action)>) {
    let spec = EnvSpec::parse(spec).unwrap();
    let env = spec.build_env().unwrap();
    let space = env.action_space();
    let coding = match &space {
        envs::Space::Discrete(n) => ActionCoding::Discrete { n: *n },
        envs::Space::Box { low, .. } => ActionCoding::Continuous { dim: low.len() },
    };
    let probe = Probe {
        coding,
        space,
        columns: Columns {
            view: true,
            state: true,
            aux_view: tau,
            bootstrap: None,
            window: None,
            features: None,
            unseen_states: false,
        },
        seen: Vec::new(),
    };
    let cfg = OffPolicyConfig {
        total_steps: steps,
        random_steps: 0,
        update_after: u64::MAX,
        buffer_size: 100_000,
        n_step,
        eval_every: u64::MAX,
        eval_episodes: 1,
        seed: 5,
        ..Default::default()
    };
    let mut t = Trainer::new(&spec, probe, &cfg).unwrap();
    t.run_until(steps - 1, &mut |_, _| Ok(())).unwrap();
    let seen = std::mem::take(&mut t.agent.seen);
    (t, seen)
}

fn row_of(_b: &Batch, i: usize, field: &Option<autograd::Tensor>) -> Vec<f32> {
    let t = field.as_ref().unwrap();
    let w = t.dims()[1];
    t.data()[i * w..(i + 1) * w].to_vec()
}

/// For Δ ∈ {0, 1, 3, 10} (observation and action delays, every start policy, n-step
/// windows, terminating and truncated episodes): every stored row's reward, true states and
/// views equal those of an undelayed run fed the same applied actions, and its views are
/// exactly what the agent saw at that decision.
#[test]
fn rows_built_from_hindsight_equal_an_undelayed_run_with_the_same_actions() {
    let cases = [
        ("cartpole", 0, 0, "random", 1),
        ("cartpole", 1, 0, "random", 3),
        ("cartpole:max_steps=40", 3, 0, "random", 2),
        ("cartpole:max_steps=60", 10, 0, "random", 3),
        ("pendulum:max_steps=50", 10, 0, "random", 1),
        ("pendulum:max_steps=50", 2, 1, "random", 3),
        ("acrobot:max_steps=45", 4, 6, "noop", 2),
        ("pendulum:max_steps=30", 3, 0, "noop", 1),
        ("cartpole:max_steps=50", 10, 0, "masked", 3),
        ("pendulum:max_steps=40", 1, 2, "masked", 1),
    ];
    let gamma = 0.9f64;
    for (env, dobs, dact, start, n) in cases {
        let delta = dobs + dact;
        let sep = if env.contains(':') { ',' } else { ':' };
        let spec_text = format!("{env}{sep}delay={dobs},action_delay={dact},start={start}");
        let tau = (delta > 1).then_some(delta / 2);
        let (trainer, seen) = probe_run(&spec_text, 700, n, tau);
        let spec = EnvSpec::parse(&spec_text).unwrap();
        let space = spec.build_env().unwrap().action_space();
        let replay = trainer.replay();
        let slots = replay.slots_in_order();
        let batch = replay.gather(&slots);
        // walk the episodes the probe saw: per episode, its views/actions and the undelayed run
        let mut row = 0usize;
        let mut step = 0usize;
        let mut episode = 0u64;
        let mut checked = 0;
        while row < slots.len() {
            // this episode's decisions: the probe's records until the view's t restarts
            let first = step;
            let mut last = step;
            while last + 1 < seen.len() && seen[last + 1].0.t > seen[last].0.t {
                last += 1;
            }
            let views: Vec<&AgentView> = seen[first..=last].iter().map(|s| &s.0).collect();
            let sent: Vec<Action> = seen[first..=last].iter().map(|s| s.1.clone()).collect();
            let t0 = views[0].t; // Δ under a no-op warm-up, else 0
            // the applied actions (start actions included) as the delay layer's hindsight has
            // them (envs/tests/delay.rs pins those against its own model)
            let mut applied: Vec<Action> = Vec::new();
            {
                let mut d = spec.build_delayed().unwrap();
                let v0 = d.reset(Some(episode_seed(5, episode)));
                assert_eq!(&v0, views[0], "the probe's first view of episode {episode}");
                let mut hs = d.take_reset_hindsight();
                for a in &sent {
                    let s = d.step(a).unwrap();
                    hs.extend(s.hindsight);
                    if s.terminated || s.truncated {
                        break;
                    }
                }
                applied.extend(hs.iter().map(|h| h.action.clone()));
            }
            // the undelayed env from the same seed, fed those actions
            let mut plain = spec.build_env().unwrap();
            let mut states = vec![plain.reset(Some(episode_seed(5, episode)))];
            let mut rewards = Vec::new();
            let mut flags = Vec::new();
            for a in &applied {
                let s = plain.step(a).unwrap();
                states.push(s.obs);
                rewards.push(s.reward);
                flags.push((s.terminated, s.truncated));
                if s.terminated || s.truncated {
                    break;
                }
            }
            let k_rows = rewards.len();
            let ended = flags.last().is_some_and(|f| f.0 || f.1);
            // the action of decision j in view encoding (start actions before 0)
            let view_action = |j: isize| -> Vec<f32> {
                let ad = match &space {
                    envs::Space::Discrete(n) => *n,
                    envs::Space::Box { low, .. } => low.len(),
                };
                if j < 0 {
                    let s = (j + delta as isize) as usize * ad;
                    views[0].actions[s..s + ad].to_vec()
                } else if (j as usize) < t0 {
                    // warm-up decisions: what the view at t0 holds
                    let s = (j as usize + delta - t0) * ad;
                    views[0].actions[s..s + ad].to_vec()
                } else {
                    encode(&sent[j as usize - t0], &space)
                }
            };
            let x = |d: isize, delay: usize| -> Vec<f32> {
                let k = (d + dact as isize - delay as isize).max(0) as usize;
                let mut v = states[k].clone();
                for j in d - delay as isize..d {
                    v.extend(view_action(j));
                }
                v
            };
            let rows_here = if ended { k_rows } else { slots.len() - row };
            for k in 0..rows_here.min(k_rows) {
                let d = k as isize - dact as isize;
                let i = row + k;
                let m = n.min(k_rows - k);
                let complete = ended || k + n <= rows_here;
                if !complete {
                    continue;
                }
                let ret: f64 = (0..m).map(|j| gamma.powi(j as i32) * rewards[k + j]).sum();
                assert!(
                    (batch.rewards.data()[i] as f64 - ret).abs() < 1e-5,
                    "{spec_text}: episode {episode} step {k}: R {} vs {ret}",
                    batch.rewards.data()[i]
                );
                assert_eq!(
                    batch.dones.data()[i],
                    if flags[k + m - 1].0 { 1.0 } else { 0.0 }
                );
                assert_eq!(
                    row_of(&batch, i, &batch.state),
                    states[k],
                    "{spec_text}: ŝ_d"
                );
                assert_eq!(
                    row_of(&batch, i, &batch.next_state),
                    states[k + m],
                    "ŝ_(d+m)"
                );
                if d >= 0 {
                    let xd = row_of(&batch, i, &batch.view);
                    assert_eq!(xd, x(d, delta), "{spec_text}: x_{d} from the undelayed run");
                    if d as usize >= t0 {
                        assert_eq!(
                            xd,
                            views[d as usize - t0].augmented(),
                            "{spec_text}: x_{d} is what the agent saw"
                        );
                    }
                    assert_eq!(
                        row_of(&batch, i, &batch.next_view),
                        x(d + m as isize, delta)
                    );
                    if let Some(tau) = tau {
                        assert_eq!(row_of(&batch, i, &batch.aux_view), x(d, tau), "x^τ_{d}");
                        assert_eq!(
                            row_of(&batch, i, &batch.next_aux_view),
                            x(d + m as isize, tau)
                        );
                    }
                    // only the agent's own decisions start samples
                    assert_eq!(replay.is_available(slots[i]), d as usize >= t0);
                } else {
                    assert!(
                        !replay.is_available(slots[i]),
                        "a start step never starts a sample"
                    );
                }
                checked += 1;
            }
            row += rows_here;
            step = last + 1;
            episode += 1;
        }
        assert!(checked > 300, "{spec_text}: only {checked} rows checked");
    }
}

/// Random delays (rlrd): a row is the agent's own step, its views are what the agent saw
/// (observation, the last K actions, one-hot delays), its reward the one it received.
#[test]
fn random_delay_rows_are_the_agents_own_steps() {
    let spec = "pendulum:stochastic=monotone,obs_min=0,obs_sup=3,act_min=0,act_sup=2,max_steps=40";
    let (trainer, seen) = probe_run(spec, 300, 1, None);
    let replay = trainer.replay();
    let slots = replay.slots_in_order();
    let b = replay.gather(&slots);
    assert_eq!(slots.len(), seen.len());
    for i in 0..slots.len() {
        assert_eq!(row_of(&b, i, &b.view), seen[i].0.augmented(), "x_{i}");
        assert_eq!(row_of(&b, i, &b.state), seen[i].0.observed);
        let a = seen[i].1.to_f64()[0] as f32;
        assert_eq!(b.actions.data()[i], a);
        if i + 1 < seen.len() && seen[i + 1].0.t > seen[i].0.t {
            assert_eq!(row_of(&b, i, &b.next_view), seen[i + 1].0.augmented());
        }
    }
}

fn plain_replay(
    capacity: usize,
    n_step: usize,
    delay: usize,
    per: Option<(f64, Priority)>,
) -> Replay {
    Replay::new(ReplayConfig {
        capacity,
        state_dim: 1,
        action: ActionCoding::Discrete { n: 3 },
        layout: ViewLayout::Constant {
            obs_delay: delay,
            action_delay: 0,
        },
        n_step,
        n_step_uniform: false,
        gamma: 0.9,
        columns: Columns {
            view: true,
            state: true,
            ..Columns::default()
        },
        prioritized: per,
        seed: 0,
    })
}

/// Pushes an episode of `len` rows whose states count up from `base`.
fn push_episode(
    r: &mut Replay,
    base: f32,
    len: usize,
    terminal: bool,
    rewards: &[f32],
    delay: usize,
) {
    r.begin_episode(vec![0.0; 3 * delay], false);
    for (t, &reward) in rewards.iter().enumerate().take(len) {
        let last = t + 1 == len;
        r.push(&Row {
            state: &[base + t as f32],
            action: &[(t % 3) as f32],
            reward,
            next_state: &[base + t as f32 + 1.0],
            terminated: last && terminal,
            truncated: last && !terminal,
            sampleable: true,
            delays: [0; 3],
            next_delays: [0; 3],
            features: &[],
            next_features: &[],
        });
    }
    r.end_episode();
}

#[test]
fn n_step_returns_match_brute_force_and_never_cross_episodes() {
    let gamma = 0.9f64;
    for n in [1usize, 3, 5] {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(n as u64);
        let mut r = plain_replay(10_000, n, 0, None);
        let mut expected = Vec::new();
        for e in 0..30 {
            let len = rng.random_range(1..12);
            let terminal = rng.random_bool(0.5);
            let rewards: Vec<f32> = (0..len).map(|_| rng.random_range(-1.0..1.0)).collect();
            let base = 1000.0 * e as f32;
            push_episode(&mut r, base, len, terminal, &rewards, 0);
            for t in 0..len {
                let m = n.min(len - t);
                let ret: f64 = (0..m)
                    .map(|k| gamma.powi(k as i32) * rewards[t + k] as f64)
                    .sum();
                expected.push((
                    base + t as f32,
                    ret as f32,
                    base + (t + m) as f32,
                    t + m == len && terminal,
                    gamma.powi(m as i32) as f32,
                ));
            }
        }
        let slots = r.slots_in_order();
        assert_eq!(
            r.available(),
            slots.len(),
            "every row of an ended episode is available"
        );
        let b = r.gather(&slots);
        for (i, e) in expected.iter().enumerate() {
            assert_eq!(b.state().data()[i], e.0);
            assert!((b.rewards.data()[i] - e.1).abs() < 1e-6, "n={n} row {i}");
            assert_eq!(
                b.next_state().data()[i],
                e.2,
                "n={n} row {i}: never crosses the episode"
            );
            assert_eq!(b.dones.data()[i], if e.3 { 1.0 } else { 0.0 });
            assert!((b.discounts.data()[i] - e.4).abs() < 1e-7);
        }
    }
}

#[test]
fn an_open_episode_offers_only_complete_windows_and_eviction_respects_view_history() {
    // n = 3: the last two rows of the open episode are not available yet
    let mut r = plain_replay(100, 3, 0, None);
    r.begin_episode(vec![], false);
    for t in 0..5 {
        r.push(&Row {
            state: &[t as f32],
            action: &[0.0],
            reward: 1.0,
            next_state: &[t as f32 + 1.0],
            terminated: false,
            truncated: false,
            sampleable: true,
            delays: [0; 3],
            next_delays: [0; 3],
            features: &[],
            next_features: &[],
        });
    }
    assert_eq!(r.available(), 3);
    r.end_episode();
    assert_eq!(r.available(), 5);
    // Δ = 4, capacity 10: once the ring wraps, the rows whose views reach an overwritten row
    // (up to Δ back) stop being available, the rest stay
    let delta = 4;
    let mut r = plain_replay(10, 1, delta, None);
    let rewards = vec![0.0; 30];
    push_episode(&mut r, 0.0, 30, true, &rewards, delta);
    assert_eq!(r.len(), 10);
    let slots = r.slots_in_order();
    let avail: Vec<bool> = slots.iter().map(|&s| r.is_available(s)).collect();
    // rows 20..29 are kept; 20..23 need rows 16..19, which are gone
    assert_eq!(
        avail,
        [
            false, false, false, false, true, true, true, true, true, true
        ]
    );
    let b = r.gather(&slots[4..5]);
    assert_eq!(b.state().data(), &[24.0]);
    assert_eq!(&b.view().data()[..1], &[20.0], "x_24 holds s_20");
    // a sample only ever draws available rows
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let s = r.sample(200, &mut rng);
    assert!(s.state().data().iter().all(|&v| v >= 24.0));
}

#[test]
fn sum_tree_search_matches_a_linear_scan() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for cap in [1usize, 5, 16, 37] {
        let mut t = SumTree::new(cap);
        let vals: Vec<f64> = (0..cap)
            .map(|i| {
                if i % 4 == 1 {
                    0.0
                } else {
                    rng.random_range(0.1..3.0)
                }
            })
            .collect();
        for (i, &v) in vals.iter().enumerate() {
            t.set(i, v);
        }
        let total: f64 = vals.iter().sum();
        assert!((t.total() - total).abs() < 1e-12);
        for _ in 0..500 {
            let mass = rng.random_range(0.0..total);
            let mut acc = 0.0;
            let want = vals.iter().position(|&v| {
                acc += v;
                mass < acc
            });
            assert_eq!(Some(t.find(mass)), want, "cap {cap}, mass {mass}");
        }
    }
}

fn filled(kind: Priority, n: usize, seed: u64) -> (Replay, Vec<f64>) {
    let mut r = plain_replay(n, 1, 0, Some((0.6, kind)));
    push_episode(&mut r, 0.0, n, true, &vec![0.0; n], 0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let td: Vec<f64> = (0..n).map(|_| rng.random_range(0.01..4.0)).collect();
    let slots = r.slots_in_order();
    r.update_priorities(&slots, &td);
    (r, td)
}

/// Exact P(i) from the definitions, independently of the trees.
fn exact_probs(kind: Priority, td: &[f64], alpha: f64) -> Vec<f64> {
    let p: Vec<f64> = match kind {
        Priority::Proportional { eps } => td.iter().map(|d| (d.abs() + eps).powf(alpha)).collect(),
        Priority::RankBased => {
            let mut order: Vec<usize> = (0..td.len()).collect();
            order.sort_by(|&a, &b| td[b].partial_cmp(&td[a]).unwrap());
            let mut p = vec![0.0; td.len()];
            for (r, &i) in order.iter().enumerate() {
                p[i] = (1.0 / (r + 1) as f64).powf(alpha);
            }
            p
        }
    };
    let s: f64 = p.iter().sum();
    p.iter().map(|v| v / s).collect()
}

#[test]
fn prioritized_sampling_frequencies_follow_the_priorities() {
    for kind in [Priority::Proportional { eps: 1e-6 }, Priority::RankBased] {
        let n = 20;
        let (mut per, td) = filled(kind, n, 11);
        let probs = exact_probs(kind, &td, 0.6);
        for (i, &p) in probs.iter().enumerate() {
            assert!((per.probability(i) - p).abs() < 1e-12, "{kind:?}: P({i})");
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut counts = vec![0f64; n];
        let rounds = 1000;
        per.set_beta(0.4);
        for _ in 0..rounds {
            let b = per.sample(32, &mut rng);
            b.slots.iter().for_each(|&i| counts[i] += 1.0);
        }
        let total = (rounds * 32) as f64;
        // chi-square against the exact probabilities: 19 dof, 1% critical value 36.19
        let chi2: f64 = counts
            .iter()
            .zip(&probs)
            .map(|(c, p)| (c - total * p).powi(2) / (total * p))
            .sum();
        assert!(chi2 < 36.19, "{kind:?}: chi-square {chi2:.1}");
    }
}

#[test]
fn importance_weights_are_normalised_by_their_maximum() {
    let n = 12;
    let kind = Priority::Proportional { eps: 0.01 };
    let (mut per, td) = filled(kind, n, 2);
    let probs = exact_probs(kind, &td, 0.6);
    let beta = 0.7;
    let max_w = probs
        .iter()
        .map(|p| (n as f64 * p).powf(-beta))
        .fold(0.0, f64::max);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    per.set_beta(beta);
    let b = per.sample(64, &mut rng);
    let w = b.weights.as_ref().unwrap();
    for (&i, &wi) in b.slots.iter().zip(w.data()) {
        let want = (n as f64 * probs[i]).powf(-beta) / max_w;
        assert!((wi as f64 - want).abs() < 1e-6, "w[{i}] {wi} vs {want}");
        assert!(wi <= 1.0 + 1e-6);
    }
    per.set_beta(0.0);
    let b0 = per.sample(16, &mut rng);
    assert!(
        b0.weights
            .unwrap()
            .data()
            .iter()
            .all(|&x| (x - 1.0).abs() < 1e-6)
    );
}

#[test]
fn new_rows_get_the_maximum_priority() {
    let mut r = plain_replay(16, 1, 0, Some((0.6, Priority::Proportional { eps: 0.0 })));
    push_episode(&mut r, 0.0, 8, true, &[0.0; 8], 0);
    let slots = r.slots_in_order();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let td: Vec<f64> = (0..8).map(|_| rng.random_range(0.01..4.0)).collect();
    r.update_priorities(&slots, &td);
    push_episode(&mut r, 100.0, 1, true, &[0.0], 0);
    let new = *r.slots_in_order().last().unwrap();
    let biggest = (0..9).map(|k| r.probability(k)).fold(0.0, f64::max);
    assert!((r.probability(new) - biggest).abs() < 1e-15);
}

/// A replay saved and restored samples the same batches and holds the same rows.
#[test]
fn checkpoint_round_trip_is_exact() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("replay_round_trip");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (mut trainer, _) = probe_run("cartpole:delay=3,max_steps=50", 500, 3, Some(1));
    let path = dir.join("replay.bin");
    trainer.save_checkpoint(&dir).unwrap();
    let replay = trainer.replay();
    let mut restored = Replay::new(replay.config().clone());
    restored.restore(&path).unwrap();
    assert_eq!(restored.available(), replay.available());
    let slots = replay.slots_in_order();
    assert_eq!(restored.slots_in_order(), slots);
    let (a, b) = (replay.gather(&slots), restored.gather(&slots));
    assert_eq!(a.view().data(), b.view().data());
    assert_eq!(a.aux_view().data(), b.aux_view().data());
    assert_eq!(a.rewards.data(), b.rewards.data());
    // a corrupt file is refused with a message
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xFF;
    std::fs::write(&path, &bytes).unwrap();
    let err = restored.restore(&path).unwrap_err().to_string();
    assert!(err.contains("checksum"), "{err}");
    let _ = &mut trainer;
}

/// Memory does not grow with Δ: bytes per row are the same at Δ = 5 and Δ = 128.
#[test]
fn bytes_per_row_do_not_depend_on_the_delay() {
    let per_row = |delay: usize| {
        Replay::new(ReplayConfig {
            capacity: 1000,
            state_dim: 17,
            action: ActionCoding::Continuous { dim: 6 },
            layout: ViewLayout::Constant {
                obs_delay: delay,
                action_delay: 0,
            },
            n_step: 1,
            n_step_uniform: false,
            gamma: 0.99,
            columns: Columns {
                view: true,
                state: true,
                ..Columns::default()
            },
            prioritized: None,
            seed: 0,
        })
        .bytes_per_row()
    };
    assert_eq!(per_row(5), per_row(128));
    assert!(per_row(128) < 200, "{} bytes", per_row(128));
}

/// A learner whose per-decision features are its view itself (`AgentView::augmented`): any
/// misalignment between a row and the decision whose features it carries shows up as a
/// feature row that differs from the view the replay rebuilds for that row.
struct FeatureProbe {
    space: envs::Space,
    width: usize,
}

impl Policy for FeatureProbe {
    fn act(&mut self, _: &AgentView, _: Mode, _: Clock, rng: &mut Xoshiro256PlusPlus) -> Action {
        self.space.sample(rng)
    }
}

impl OffPolicyLearner for FeatureProbe {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            features: Some(self.width),
            ..Columns::default()
        }
    }
    fn action_coding(&self) -> ActionCoding {
        match &self.space {
            envs::Space::Discrete(n) => ActionCoding::Discrete { n: *n },
            envs::Space::Box { low, .. } => ActionCoding::Continuous { dim: low.len() },
        }
    }
    fn gamma(&self) -> f64 {
        0.5
    }
    fn batch_size(&self) -> usize {
        usize::MAX
    }
    fn features(&mut self, view: &AgentView) -> Vec<f32> {
        view.augmented()
    }
    fn learn(&mut self, _: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        unreachable!()
    }
    fn save(&self, _: &Path) -> Result<(), RlError> {
        Ok(())
    }
    fn load(&mut self, _: &Path) -> Result<(), RlError> {
        Ok(())
    }
}

/// The features column carries f_d of each row's own decision and f_{d+m} of the decision
/// m rows later (the terminal view at an episode's end), for observation and action delays,
/// every start policy and i.i.d. staleness; with `n_step_uniform` the lengths m are uniform
/// over 1..=n; and the column survives a checkpoint round trip.
#[test]
fn features_column_pairs_each_row_with_its_own_decision() {
    let cases = [
        ("pendulum:max_steps=40,delay=0", 3, false),
        ("pendulum:max_steps=40,delay=5,start=masked", 4, true),
        ("cartpole:max_steps=60,delay=3,action_delay=2", 2, false),
        ("acrobot:max_steps=45,delay=4,start=noop", 3, true),
        (
            "pendulum:max_steps=35,delay=6,stochastic=iid,start=masked",
            5,
            true,
        ),
    ];
    for (spec_text, n, uniform) in cases {
        let spec = EnvSpec::parse(spec_text).unwrap();
        let space = spec.build_env().unwrap().action_space();
        let width = rl::trainer::agent_dims(&spec).unwrap().view_dim;
        let cfg = OffPolicyConfig {
            total_steps: 2_000,
            random_steps: 0,
            update_after: u64::MAX,
            buffer_size: 100_000,
            n_step: n,
            n_step_uniform: uniform,
            eval_every: u64::MAX,
            eval_episodes: 1,
            seed: 3,
            ..Default::default()
        };
        let mut t = Trainer::new(&spec, FeatureProbe { space, width }, &cfg).unwrap();
        t.run_until(1_999, &mut |_, _| Ok(())).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let mut replay_copy = {
            let dir = std::env::temp_dir().join(format!("features-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let p = dir.join("replay.bin");
            t.replay().save(&p).unwrap();
            let mut r = Replay::new(t.replay().config().clone());
            r.restore(&p).unwrap();
            r
        };
        let batch = replay_copy.sample(4_000, &mut rng);
        let (v, nv) = (batch.view(), batch.next_view());
        let (f, nf) = (batch.features(), batch.next_features());
        assert!(
            v.data() == f.data(),
            "{spec_text}: f_d is not the view of d"
        );
        assert!(
            nv.data() == nf.data(),
            "{spec_text}: f_(d+m) is not the view of d+m"
        );
        // the lengths: γ^m with γ = 1/2
        let mut counts = vec![0usize; n + 1];
        for &g in batch.discounts.data() {
            let m = (-(g as f64).log2()).round() as usize;
            counts[m] += 1;
        }
        if uniform {
            // episode ends shorten a few windows; otherwise each m in 1..=n has ~1/n
            for (m, &c) in counts.iter().enumerate().skip(1) {
                let share = c as f64 / 4_000.0;
                assert!(
                    (share - 1.0 / n as f64).abs() < 0.05,
                    "{spec_text}: m = {m} in {share:.3} of samples ({counts:?})"
                );
            }
        } else {
            assert!(
                counts[n] > 3_500,
                "{spec_text}: fixed n, lengths {counts:?}"
            );
        }
    }
}
