//! DQN / Double DQN: the update rule on constructed cases (learning: tests/learning/classic.rs).

mod common;

use autograd::Tensor;
use common::replay::replay_of;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::dqn::{Dqn, DqnConfig};
use rl::common::q::{QNetwork, TargetUpdate, TdLoss};
use rl::learner::{Clock, OffPolicyLearner, UpdateContext};
use rl::replay::{ActionCoding, Columns};

fn ctx() -> UpdateContext {
    UpdateContext {
        clock: Clock::default(),
        update: 0,
    }
}
fn loss_of(agent: &Dqn) -> f64 {
    agent.metrics(Clock::default())[0].1
}
fn columns() -> Columns {
    Columns {
        view: true,
        ..Columns::default()
    }
}

#[test]
fn double_dqn_lets_the_online_net_choose_and_the_target_net_score() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    for double in [false, true] {
        let mut agent = Dqn::new(
            3,
            4,
            DqnConfig {
                double,
                loss: TdLoss::Mse,
                max_grad_norm: 0.0,
                batch_size: 4,
                ..Default::default()
            },
            &mut rng,
        );
        // make the target network differ from the online one
        agent.target_q = QNetwork::new(3, 4, &[120, 84], false, &mut rng);
        let (obs, next) = (vec![0.1, -0.2, 0.3], vec![0.4, 0.0, -0.1]);
        // a truncated (not terminal) one-step transition: it bootstraps with γ = 0.99
        let mut replay = replay_of(
            &[(obs.clone(), vec![2.0], 0.5, next.clone(), false)],
            ActionCoding::Discrete { n: 4 },
            columns(),
        );
        let next_t = Tensor::from_vec([1, 3], next);
        let (q_on, q_tg) = (agent.q.q_values(&next_t), agent.target_q.q_values(&next_t));
        let argmax = |q: &[f32]| {
            q.iter()
                .enumerate()
                .fold(0, |b, (i, &v)| if v > q[b] { i } else { b })
        };
        let chosen = if double { argmax(&q_on) } else { argmax(&q_tg) };
        let y = 0.5 + 0.99 * q_tg[chosen];
        let q_sa = agent.q.q_values(&Tensor::from_vec([1, 3], obs))[2];
        agent.update(&mut replay, ctx(), &mut rng);
        // the MSE loss of the (repeated) single sample is exactly that of this target
        assert!(
            (loss_of(&agent) - (q_sa - y).powi(2) as f64).abs() < 1e-5,
            "double={double}"
        );
    }
}

#[test]
fn terminal_transitions_do_not_bootstrap() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut agent = Dqn::new(
        2,
        2,
        DqnConfig {
            loss: TdLoss::Mse,
            batch_size: 2,
            ..Default::default()
        },
        &mut rng,
    );
    let obs = vec![0.3, 0.1];
    let mut replay = replay_of(
        &[(obs.clone(), vec![1.0], -1.0, vec![5.0, 5.0], true)],
        ActionCoding::Discrete { n: 2 },
        columns(),
    );
    let q_sa = agent.q.q_values(&Tensor::from_vec([1, 2], obs))[1];
    agent.update(&mut replay, ctx(), &mut rng);
    assert!(
        (loss_of(&agent) - (q_sa + 1.0).powi(2) as f64).abs() < 1e-5,
        "y = r for a terminal state"
    );
}

#[test]
fn repeated_updates_fit_a_fixed_batch_and_the_dueling_head_works() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    for dueling in [false, true] {
        let cfg = DqnConfig {
            dueling,
            target: TargetUpdate::Hard { period: 1_000_000 },
            batch_size: 64,
            ..Default::default()
        };
        let mut agent = Dqn::new(4, 3, cfg, &mut rng);
        let ts: Vec<_> = (0..64)
            .map(|i| {
                let x = i as f32 / 64.0;
                (
                    vec![x, 1.0 - x, x * x, 0.5],
                    vec![(i % 3) as f32],
                    x,
                    vec![0.0; 4],
                    true,
                )
            })
            .collect();
        let mut replay = replay_of(&ts, ActionCoding::Discrete { n: 3 }, columns());
        agent.update(&mut replay, ctx(), &mut rng);
        let first = loss_of(&agent);
        for _ in 0..300 {
            agent.update(&mut replay, ctx(), &mut rng);
        }
        let last = loss_of(&agent);
        assert!(
            last < 0.05 * first,
            "dueling={dueling}: loss {first} -> {last}"
        );
    }
}

/// `hidden = []` (the IB thesis's 0-hidden-layer rows) is a linear Q-network: it validates,
/// has (input + 1) · actions parameters (one more bias-and-weight row with a dueling value
/// head on the input), and learns a batch.
#[test]
fn zero_hidden_layers_is_a_linear_q_network_that_learns() {
    use nn::Module;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for dueling in [false, true] {
        let cfg = DqnConfig {
            hidden: vec![],
            dueling,
            loss: TdLoss::Mse,
            batch_size: 8,
            ..Default::default()
        };
        cfg.validate().unwrap();
        let (input, actions) = (5, 3);
        let mut agent = Dqn::new(input, actions, cfg, &mut rng);
        let value_head = if dueling { input + 1 } else { 0 };
        assert_eq!(
            agent.q.num_params(),
            (input + 1) * actions + value_head,
            "dueling={dueling}"
        );
        let ts: Vec<_> = (0..8)
            .map(|i| {
                let x = i as f32 / 8.0;
                (
                    vec![x, -x, 0.5, x * x, 1.0],
                    vec![(i % 3) as f32],
                    x,
                    vec![0.0; 5],
                    true,
                )
            })
            .collect();
        let mut replay = replay_of(&ts, ActionCoding::Discrete { n: 3 }, columns());
        agent.update(&mut replay, ctx(), &mut rng);
        let first = loss_of(&agent);
        assert!(
            first.is_finite() && first > 0.0,
            "dueling={dueling}: {first}"
        );
        for _ in 0..50 {
            agent.update(&mut replay, ctx(), &mut rng);
        }
        assert!(loss_of(&agent) < first, "dueling={dueling}");
    }
    let zero = DqnConfig {
        hidden: vec![4, 0],
        ..Default::default()
    };
    assert!(
        zero.validate().is_err(),
        "a zero-width layer is still refused"
    );
}

/// SGD with momentum 0.9 (the IB thesis's Keras optimiser) fits a fixed batch: its loss
/// falls over 50 updates.
#[test]
fn sgd_with_momentum_fits_a_fixed_batch() {
    use rl::algorithms::dqn::{DqnOptimizer, QOptimizer};
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let cfg = DqnConfig {
        hidden: vec![32],
        lr: 1e-2,
        optimizer: DqnOptimizer::Sgd {
            momentum: 0.9,
            nesterov: false,
        },
        loss: TdLoss::Mse,
        target: TargetUpdate::Hard { period: 1_000_000 },
        batch_size: 32,
        ..Default::default()
    };
    cfg.validate().unwrap();
    let mut agent = Dqn::new(4, 3, cfg, &mut rng);
    assert!(matches!(agent.opt, QOptimizer::Sgd(_)));
    let ts: Vec<_> = (0..32)
        .map(|i| {
            let x = i as f32 / 32.0;
            (
                vec![x, 1.0 - x, x * x, 0.5],
                vec![(i % 3) as f32],
                x,
                vec![0.0; 4],
                true,
            )
        })
        .collect();
    let mut replay = replay_of(&ts, ActionCoding::Discrete { n: 3 }, columns());
    agent.update(&mut replay, ctx(), &mut rng);
    let first = loss_of(&agent);
    for _ in 0..50 {
        agent.update(&mut replay, ctx(), &mut rng);
    }
    let last = loss_of(&agent);
    assert!(last < 0.5 * first, "loss {first} -> {last}");
}

/// `agent.optimizer` reads as `{ kind = "adam" }` (the default) or `{ kind = "sgd",
/// momentum = 0.9 }`, and momentum outside [0, 1) is refused.
#[test]
fn the_optimizer_key_spellings() {
    use rl::algorithms::dqn::DqnOptimizer;
    let read = |t: &str| toml::from_str::<DqnConfig>(t);
    assert_eq!(read("").unwrap().optimizer, DqnOptimizer::Adam);
    assert_eq!(
        read(r#"optimizer = { kind = "adam" }"#).unwrap().optimizer,
        DqnOptimizer::Adam
    );
    let sgd = read(r#"optimizer = { kind = "sgd", momentum = 0.9 }"#).unwrap();
    assert_eq!(
        sgd.optimizer,
        DqnOptimizer::Sgd {
            momentum: 0.9,
            nesterov: false
        }
    );
    sgd.validate().unwrap();
    let bad = read(r#"optimizer = { kind = "sgd", momentum = 1.0 }"#).unwrap();
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("agent.optimizer.momentum"), "{err}");
    assert!(read(r#"optimizer = { kind = "sgd", momentun = 0.9 }"#).is_err());
}

/// `loss = "mse_all_outputs"` is Keras's `mse` on full target vectors, the IB thesis code's
/// `model.fit(x, y)`: y = Q(x, ·) with y_a replaced at the taken action, the mean over the
/// batch and every output. Computed here that way, from the Q-values, and compared.
#[test]
fn mse_all_outputs_is_keras_fit_on_full_target_vectors() {
    use autograd::Graph;
    use rl::common::q::td_loss;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let q = QNetwork::<f64>::new(5, 27, &[8], false, &mut rng);
    let (b, actions) = (4, [0usize, 26, 13, 5]);
    let x = Tensor::from_fn([b, 5], |i| (i as f64 * 0.37).sin());
    let y = Tensor::from_fn([b, 1], |i| -(i as f64) - 0.5);
    let mut g = Graph::inference();
    let (xv, yv) = (g.constant(x.clone()), g.constant(y.clone()));
    let (loss, _, _) = td_loss(&mut g, &q, xv, &actions, yv, TdLoss::MseAllOutputs, None);
    let ours = g.item(loss);
    let q_all = {
        let qv = q.forward(&mut g, xv);
        g.data(qv).to_vec()
    };
    // Keras: targets = predictions, except the taken action's entry; mean over b × 27
    let mut keras = 0.0;
    for i in 0..b {
        for a in 0..27 {
            let pred = q_all[i * 27 + a];
            let target = if a == actions[i] { y.data()[i] } else { pred };
            keras += (pred - target).powi(2);
        }
    }
    keras /= (b * 27) as f64;
    assert!(
        (ours - keras).abs() <= 1e-12 * keras.abs().max(1.0),
        "{ours} vs {keras}"
    );
}
