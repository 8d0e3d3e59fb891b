//! SUNRISE's parts against independent computations (algorithms.md §5–6): the bootstrap masks
//! against Bernoulli(β) by χ² (with the all-zero rule), the backup weight and the members'
//! loss weights against a batch worked by hand, the batched ensemble against its members as
//! plain networks, UCB against mean + λ·std computed from those plain networks, evaluation as
//! the mean of the members' deterministic actions, and the firewall rule for BPQL's critics.

use autograd::{Graph, Tensor};
use envs::{Action, AgentView, EnvSpec};
use nn::heads::standard_normal;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::bpql::Bpql;
use rl::algorithms::sac::{Sac, SacConfig};
use rl::algorithms::sunrise_sac::SunriseSac;
use rl::common::sunrise::{
    Normalise, SunriseConfig, Weighting, backup_weight, backup_weights, episode_member,
    member_weights,
};
use rl::learner::{Clock, Mode, Policy};
use rl::replay::{ActionCoding, BootstrapMasks, Columns, Replay, ReplayConfig, Row, ViewLayout};
use rl::trainer::agent_dims;

fn mask_replay(members: usize, p: f64, rows: usize, seed: u64) -> Replay {
    let mut r = empty_mask_replay(members, p, rows, seed);
    r.begin_episode(Vec::new(), false);
    for t in 0..rows {
        r.push(&Row {
            state: &[t as f32],
            action: &[0.0],
            reward: 0.0,
            next_state: &[t as f32 + 1.0],
            terminated: t + 1 == rows,
            truncated: false,
            sampleable: true,
            delays: [0; 3],
            next_delays: [0; 3],
            features: &[],
            next_features: &[],
        });
    }
    r.end_episode();
    r
}

fn empty_mask_replay(members: usize, p: f64, rows: usize, seed: u64) -> Replay {
    Replay::new(ReplayConfig {
        capacity: rows,
        state_dim: 1,
        action: ActionCoding::Discrete { n: 2 },
        layout: ViewLayout::Constant {
            obs_delay: 0,
            action_delay: 0,
        },
        n_step: 1,
        n_step_uniform: false,
        gamma: 0.99,
        columns: Columns {
            bootstrap: Some(BootstrapMasks { members, p }),
            ..Columns::default()
        },
        prioritized: None,
        seed,
    })
}

/// Every row's mask as a bit pattern (member i = bit i).
fn patterns(r: &Replay, members: usize) -> Vec<usize> {
    let b = r.gather(&r.slots_in_order());
    let m = b.masks.expect("the masks column");
    assert_eq!(m.dims(), [r.len(), members]);
    m.data()
        .chunks(members)
        .map(|row| {
            row.iter().enumerate().fold(0, |acc, (i, &v)| {
                assert!(v == 0.0 || v == 1.0, "a mask value {v}");
                acc | ((v as usize) << i)
            })
        })
        .collect()
}

/// The masks' patterns follow Bernoulli(β)^N with the all-zero mass moved to one uniformly
/// chosen member: χ² over the 2^N − 1 possible patterns below the 0.1 % critical value, on
/// three (N, β) settings with seeds of their own; β = 1 sets every bit.
#[test]
fn bootstrap_masks_are_bernoulli_with_the_all_zero_rule() {
    // χ² critical values at p = 0.001 for 6 and 14 degrees of freedom
    for (members, beta, seed, critical) in [
        (3, 0.3, 11, 22.458),
        (3, 0.5, 12, 22.458),
        (4, 0.2, 13, 36.123),
    ] {
        let rows = 40_000;
        let r = mask_replay(members, beta, rows, seed);
        let pats = patterns(&r, members);
        let mut counts = vec![0usize; 1 << members];
        for &p in &pats {
            counts[p] += 1;
        }
        assert_eq!(counts[0], 0, "an all-zero mask was stored");
        let mut chi2 = 0.0;
        for (pat, &c) in counts.iter().enumerate().skip(1) {
            let k = pat.count_ones() as i32;
            let mut prob = beta.powi(k) * (1.0 - beta).powi(members as i32 - k);
            if k == 1 {
                prob += (1.0 - beta).powi(members as i32) / members as f64;
            }
            let expected = prob * rows as f64;
            chi2 += (c as f64 - expected).powi(2) / expected;
        }
        assert!(
            chi2 < critical,
            "N {members}, β {beta}: χ² {chi2:.1} ≥ {critical} (counts {counts:?})"
        );
    }
    let all = patterns(&mask_replay(5, 1.0, 500, 3), 5);
    assert!(all.iter().all(|&p| p == 0b11111));
}

/// The masks are drawn once, when a row is stored: sampling them twice gives the same bits,
/// and a replay saved and restored holds the same masks.
#[test]
fn masks_are_stored_with_the_rows_and_checkpointed() {
    let r = mask_replay(5, 0.5, 2_000, 21);
    let first = patterns(&r, 5);
    assert_eq!(first, patterns(&r, 5));
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sunrise_masks");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("replay.bin");
    r.save(&path).unwrap();
    assert_ne!(
        patterns(&mask_replay(5, 0.5, 2_000, 999), 5),
        first,
        "another seed draws other masks"
    );
    let mut back = empty_mask_replay(5, 0.5, 2_000, 21);
    back.restore(&path).unwrap();
    assert_eq!(patterns(&back, 5), first);
}

/// w = sigmoid(−σ̂T) + 0.5 on a batch worked out by hand (Python's math module for the
/// exponentials), with σ̂ the population std over members and twin critics, and the
/// members' weights m·w/Z under both normalisers.
#[test]
fn backup_weights_and_member_weights_match_a_hand_computed_batch() {
    // N = 2 members, B = 3 samples; Q̄_i1 and Q̄_i2 laid out [N, B, 1]
    let q1 = [1.0f32, 0.0, 5.0, 3.0, 0.0, 5.0];
    let q2 = [2.0f32, 0.0, 1.0, 2.0, 0.0, 1.0];
    // sample 0: {1, 3, 2, 2}: mean 2, variance (1 + 1 + 0 + 0)/4 = 0.5, σ̂ = 0.70711
    // sample 1: {0, 0, 0, 0}: σ̂ = 0, w = 1
    // sample 2: {5, 5, 1, 1}: σ̂ = 2
    let cfg = SunriseConfig {
        members: 2,
        temperature: 1.0,
        ..SunriseConfig::default()
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let w = backup_weights(&[&q1, &q2], 3, &cfg, &mut rng);
    // 1/(1 + e^0.70711) + 0.5 = 0.830238, 1/(1 + e^2) + 0.5 = 0.619203
    let expected = [0.830_238f32, 1.0, 0.619_203];
    for (got, want) in w.iter().zip(expected) {
        assert!((got - want).abs() < 1e-5, "{w:?} vs {expected:?}");
    }
    assert!((backup_weight(0.0, 20.0) - 1.0).abs() < 1e-12);
    assert!((backup_weight(1e9, 20.0) - 0.5).abs() < 1e-12);
    let none = SunriseConfig {
        weighting: Weighting::None,
        ..cfg.clone()
    };
    assert_eq!(backup_weights(&[&q1, &q2], 3, &none, &mut rng), [1.0; 3]);
    let random = SunriseConfig {
        weighting: Weighting::Random,
        ..cfg
    };
    let rw: Vec<f32> = (0..300)
        .flat_map(|_| backup_weights(&[&q1, &q2], 3, &random, &mut rng))
        .collect();
    assert!(rw.iter().all(|v| (0.5..=1.0).contains(v)));
    let mean = rw.iter().sum::<f32>() / rw.len() as f32;
    assert!(
        (mean - 0.75).abs() < 0.02,
        "U[0.5, 1] has mean 0.75, not {mean}"
    );
    // masks [B, N]: member 0 trains on samples 0, 1; member 1 on samples 1, 2
    let masks = Tensor::from_vec([3, 2], vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
    let mean = member_weights(&masks, Some(&expected), None, Normalise::Mean);
    assert_eq!(mean.dims(), [2, 3, 1]);
    let want_mean = [0.830_238 / 2.0, 0.5, 0.0, 0.0, 0.5, 0.619_203 / 2.0];
    let plus_one = member_weights(&masks, Some(&expected), None, Normalise::MaskSumPlusOne);
    let want_plus = [
        0.830_238 / 3.0,
        1.0 / 3.0,
        0.0,
        0.0,
        1.0 / 3.0,
        0.619_203 / 3.0,
    ];
    for (t, want) in [(&mean, want_mean), (&plus_one, want_plus)] {
        for (got, w) in t.data().iter().zip(want) {
            assert!((got - w).abs() < 1e-6, "{:?} vs {want:?}", t.data());
        }
    }
    // PER's importance weights multiply in; a member without samples gets no weight
    let is = Tensor::from_vec([3, 1], vec![0.5, 1.0, 2.0]);
    let with_is = member_weights(&masks, None, Some(&is), Normalise::Mean);
    assert_eq!(with_is.data(), [0.25, 0.5, 0.0, 0.0, 0.5, 1.0]);
    let lonely = Tensor::from_vec([2, 2], vec![1.0, 0.0, 1.0, 0.0]);
    let w0 = member_weights(&lonely, None, None, Normalise::Mean);
    assert_eq!(w0.data(), [0.5, 0.5, 0.0, 0.0]);
}

fn learner<B: rl::common::sac::SacFamily>(env: &str, lambda: f64, seed: u64) -> SunriseSac<B> {
    let dims = agent_dims(&EnvSpec::parse(env).unwrap()).unwrap();
    let cfg = SacConfig {
        hidden: vec![16, 16],
        ..SacConfig::default()
    };
    let ens = SunriseConfig {
        members: 4,
        ucb_lambda: lambda,
        ..SunriseConfig::default()
    };
    SunriseSac::<B>::for_env(&dims, cfg, ens, seed).unwrap()
}

/// The batched ensemble is its members: each slice of the batched actor and critics equals
/// the plain network copied out by `member(i)`.
#[test]
fn the_batched_ensemble_equals_its_members_as_plain_networks() {
    let l = learner::<Sac>("pendulum", 1.0, 5);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(6);
    let (n, b) = (4, 7);
    let x = standard_normal::<f32>([b, 3], &mut rng);
    let eps = standard_normal::<f32>([n, b, 1], &mut rng);
    let mut g = Graph::inference();
    let xv = g.constant_ref(&x);
    let (a, logp) = l.actor.sample(&mut g, &l.head, xv, eps.clone());
    let (q1, q2) = l.critic.both(&mut g, xv, a);
    let (a, logp, q1, q2) = (g.data(a), g.data(logp), g.data(q1), g.data(q2));
    for i in 0..n {
        let actor = l.actor.member(i);
        let critic = l.critic.member(i);
        let mut h = Graph::inference();
        let xv = h.constant_ref(&x);
        let e = Tensor::from_vec([b, 1], eps.data()[i * b..(i + 1) * b].to_vec());
        let (ai, lpi) = actor.sample(&mut h, &l.head, xv, e);
        let (c1, c2) = critic.both(&mut h, xv, ai);
        for (batched, plain) in [
            (&a[i * b..(i + 1) * b], h.data(ai)),
            (&logp[i * b..(i + 1) * b], h.data(lpi)),
            (&q1[i * b..(i + 1) * b], h.data(c1)),
            (&q2[i * b..(i + 1) * b], h.data(c2)),
        ] {
            for (u, v) in batched.iter().zip(plain) {
                assert!(
                    (u - v).abs() <= 1e-5 * (1.0 + v.abs()),
                    "member {i}: {u} vs {v}"
                );
            }
        }
    }
}

/// UCB executes the proposal with the largest mean + λ·std over the 2N online critics,
/// computed here from the members as plain networks; on the drawn states the choice with
/// λ = 10 differs from the mean's choice at least once, so the std term is exercised.
#[test]
fn ucb_picks_the_argmax_of_mean_plus_lambda_std() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
    let mut differed = 0;
    for lambda in [0.5, 10.0] {
        let mut l = learner::<Sac>("pendulum", lambda, 9);
        // scale the critics' outputs so their disagreement is not tiny
        for mlp in [&mut l.critic.q1, &mut l.critic.q2] {
            use nn::Module;
            mlp.layers
                .last_mut()
                .unwrap()
                .visit_mut(&mut |p| p.value.data_mut().iter_mut().for_each(|v| *v *= 30.0));
        }
        for _ in 0..40 {
            let x: Vec<f32> = standard_normal::<f32>([3], &mut rng).data().to_vec();
            let proposals: Vec<f32> = (0..4)
                .map(|_| rand::RngExt::random_range(&mut rng, -2.0..2.0))
                .collect();
            let xt = Tensor::from_vec([1, 3], x.clone());
            let mut values = vec![Vec::new(); 4];
            for i in 0..4 {
                let c = l.critic.member(i);
                for (j, v) in values.iter_mut().enumerate() {
                    let mut g = Graph::inference();
                    let (xv, av) = (
                        g.constant_ref(&xt),
                        g.constant(Tensor::from_vec([1, 1], vec![proposals[j]])),
                    );
                    let (q1, q2) = c.both(&mut g, xv, av);
                    v.push(g.data(q1)[0] as f64);
                    v.push(g.data(q2)[0] as f64);
                }
            }
            let score = |v: &Vec<f64>, lam: f64| {
                let m = v.iter().sum::<f64>() / 8.0;
                let sd = (v.iter().map(|q| (q - m).powi(2)).sum::<f64>() / 8.0).sqrt();
                m + lam * sd
            };
            let best = |lam: f64| {
                (0..4)
                    .max_by(|&p, &q| score(&values[p], lam).total_cmp(&score(&values[q], lam)))
                    .unwrap()
            };
            assert_eq!(l.ucb_choice(&x, &proposals), best(lambda), "λ {lambda}");
            if best(lambda) != best(0.0) {
                differed += 1;
            }
        }
    }
    assert!(differed > 0, "the std term never changed a choice");
}

/// Evaluation acts with the mean of the members' deterministic actions; with λ = 0 a training
/// episode's member is fixed by the episode number, and the members take turns.
#[test]
fn evaluation_averages_the_members_and_lambda_zero_draws_a_member_per_episode() {
    let mut l = learner::<Sac>("pendulum", 0.0, 10);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let obs = vec![0.3f32, -0.9, 0.4];
    let view = AgentView::of_state(&obs);
    let Action::F32(a) = l.act(&view, Mode::Greedy, Clock::default(), &mut rng) else {
        panic!("a continuous action")
    };
    let mean: f32 = (0..4)
        .map(|i| {
            let m = l.actor.member(i);
            rl::common::sac::act(&m, &l.head, &obs, false, &mut rng)[0]
        })
        .sum::<f32>()
        / 4.0;
    assert!((a[0] - mean).abs() < 1e-5, "{} vs {mean}", a[0]);
    let mut seen = [0usize; 4];
    for e in 0..4000 {
        let j = episode_member(77, e, 4);
        assert_eq!(j, episode_member(77, e, 4));
        seen[j] += 1;
    }
    assert!(seen.iter().all(|&c| (900..1100).contains(&c)), "{seen:?}");
}

/// BPQL's β-critics read the true state, which a delayed agent does not see when it acts:
/// its SUNRISE version refuses UCB (λ > 0) with a clear error and builds with λ = 0.
#[test]
fn sunrise_bpql_refuses_ucb_on_critics_that_read_the_true_state() {
    let dims = agent_dims(&EnvSpec::parse("pendulum:delay=3").unwrap()).unwrap();
    let ens = SunriseConfig::default();
    let err = SunriseSac::<Bpql>::for_env(&dims, SacConfig::default(), ens.clone(), 1)
        .err()
        .expect("λ = 1 on β-critics must be refused")
        .to_string();
    assert!(
        err.contains("ucb_lambda") && err.contains("true state"),
        "{err}"
    );
    let ok = SunriseConfig {
        ucb_lambda: 0.0,
        ..ens
    };
    assert!(SunriseSac::<Bpql>::for_env(&dims, SacConfig::default(), ok, 1).is_ok());
}

/// SUNRISE-DQN's UCB over discrete actions: argmax_a mean_i Q_i(x, a) + λ std_i Q_i(x, a)
/// from the members as plain Q-networks; evaluation takes the mean's argmax.
#[test]
fn sunrise_dqn_ucb_picks_the_argmax_over_actions() {
    use rl::algorithms::dqn::DqnConfig;
    use rl::algorithms::sunrise_dqn::SunriseDqn;
    let dims = agent_dims(&EnvSpec::parse("acrobot").unwrap()).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(31);
    let mut changed = 0;
    for lambda in [0.3, 5.0] {
        let cfg = DqnConfig {
            hidden: vec![16],
            dueling: true,
            ..DqnConfig::default()
        };
        let ens = SunriseConfig {
            members: 5,
            ucb_lambda: lambda,
            ..SunriseConfig::default()
        };
        let l = SunriseDqn::for_env(&dims, cfg, ens, 4).unwrap();
        for _ in 0..50 {
            let x: Vec<f32> = standard_normal::<f32>([6], &mut rng).data().to_vec();
            let xt = Tensor::from_vec([1, 6], x.clone());
            let q: Vec<Vec<f64>> = (0..5)
                .map(|i| {
                    l.q.member(i)
                        .q_values(&xt)
                        .iter()
                        .map(|&v| v as f64)
                        .collect()
                })
                .collect();
            let score = |a: usize, lam: f64| {
                let v: Vec<f64> = q.iter().map(|qi| qi[a]).collect();
                let m = v.iter().sum::<f64>() / 5.0;
                let sd = (v.iter().map(|u| (u - m).powi(2)).sum::<f64>() / 5.0).sqrt();
                m + lam * sd
            };
            let best = |lam: f64| {
                (0..3)
                    .max_by(|&a, &b| score(a, lam).total_cmp(&score(b, lam)))
                    .unwrap()
            };
            assert_eq!(l.ucb_action(&x, lambda), best(lambda));
            assert_eq!(l.ucb_action(&x, 0.0), best(0.0));
            changed += usize::from(best(lambda) != best(0.0));
        }
    }
    assert!(changed > 0, "the std term never changed an action");
}

/// Each member's gradient norm is clipped on its own: a member with a huge gradient is scaled
/// down to the bound while the others keep theirs bit for bit.
#[test]
fn ensemble_gradients_are_clipped_per_member() {
    use autograd::{Graph, Param};
    let w = Param::new(Tensor::from_vec(
        [3, 2, 1],
        vec![1.0f32, 1.0, 1.0, 1.0, 1.0, 1.0],
    ));
    let mut g = Graph::new();
    let wv = g.param(&w);
    // loss = Σ_i c_i Σ_j w_ij with c = (100, 0.1, 0.2): gradient c_i per member
    let c = g.constant(Tensor::from_vec([3, 1, 1], vec![100.0, 0.1, 0.2]));
    let p = g.mul(wv, c);
    let loss = g.sum(p);
    let mut grads = g.backward(loss);
    let norms = grads.clip_norm_per_member(1.0, 3);
    let expect = [100.0 * 2f32.sqrt(), 0.1 * 2f32.sqrt(), 0.2 * 2f32.sqrt()];
    for (n, e) in norms.iter().zip(expect) {
        assert!((n - e).abs() < 1e-4, "{norms:?}");
    }
    let gw = grads.of(&w).unwrap().data();
    let clipped = (gw[0] * gw[0] + gw[1] * gw[1]).sqrt();
    assert!((clipped - 1.0).abs() < 1e-4, "member 0's norm {clipped}");
    assert_eq!(&gw[2..], &[0.1, 0.1, 0.2, 0.2]);
}

/// The members' products run on the rayon pool; each is the same single-threaded product
/// whatever the thread count, so a seeded run learns the same bits on 1 and 2 threads.
#[test]
fn sunrise_learns_the_same_bits_on_one_and_two_threads() {
    use nn::Module;
    use rl::trainer::{OffPolicyConfig, Trainer};
    let run = |threads: usize| -> Vec<f32> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let spec = EnvSpec::parse("pendulum:delay=2").unwrap();
            let dims = agent_dims(&spec).unwrap();
            let cfg = SacConfig {
                hidden: vec![32, 32],
                batch_size: 64,
                ..SacConfig::default()
            };
            let learner =
                SunriseSac::<Sac>::for_env(&dims, cfg, SunriseConfig::default(), 3).unwrap();
            let loop_cfg = OffPolicyConfig {
                total_steps: 800,
                random_steps: 300,
                update_after: 300,
                eval_every: u64::MAX,
                seed: 3,
                ..OffPolicyConfig::default()
            };
            let mut t = Trainer::new(&spec, learner, &loop_cfg).unwrap();
            use rl::learner::Learner;
            t.run_until(800, &mut |_, _| Ok(())).unwrap();
            let mut params = Vec::new();
            t.agent
                .actor
                .visit(&mut |p| params.extend_from_slice(p.value.data()));
            t.agent
                .critic
                .visit(&mut |p| params.extend_from_slice(p.value.data()));
            params
        })
    };
    let (one, two) = (run(1), run(2));
    assert!(
        one.iter()
            .zip(&two)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    assert_eq!(one.len(), two.len());
}
