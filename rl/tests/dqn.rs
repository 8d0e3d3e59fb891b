//! DQN / Double DQN: the update rule on constructed cases (learning: tests/learning.rs).

use autograd::Tensor;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::buffers::{ReplayBuffer, Transition};
use rl::dqn::{Dqn, DqnConfig, QNetwork, TdLoss};

fn batch_of(ts: &[Transition]) -> rl::buffers::Batch {
    let mut b = ReplayBuffer::new(ts.len(), ts[0].obs.len(), 1);
    for t in ts {
        b.push(t);
    }
    b.gather((0..ts.len()).collect())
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
                ..Default::default()
            },
            &mut rng,
        );
        // make the target network differ from the online one
        agent.q_target = QNetwork::new(3, 4, &[120, 84], false, &mut rng);
        let t = Transition {
            obs: vec![0.1, -0.2, 0.3],
            action: vec![2.0],
            reward: 0.5,
            next_obs: vec![0.4, 0.0, -0.1],
            terminated: false,
            discount: 0.9,
        };
        let batch = batch_of(std::slice::from_ref(&t));
        let next = Tensor::from_vec([1, 3], t.next_obs.clone());
        let (q_on, q_tg) = (agent.q.q_values(&next), agent.q_target.q_values(&next));
        let argmax = |q: &[f32]| {
            q.iter()
                .enumerate()
                .fold(0, |b, (i, &v)| if v > q[b] { i } else { b })
        };
        let chosen = if double { argmax(&q_on) } else { argmax(&q_tg) };
        let y = 0.5 + 0.9 * q_tg[chosen];
        let q_sa = agent.q.q_values(&batch.obs)[2];
        let stats = agent.update(&batch, None);
        // MSE loss and |δ| of the single sample are exactly those of this target
        assert!(
            (stats.td_errors[0] - (q_sa - y).abs() as f64).abs() < 1e-6,
            "double={double}"
        );
        assert!((stats.loss - (q_sa - y).powi(2)).abs() < 1e-5);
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
            ..Default::default()
        },
        &mut rng,
    );
    let t = Transition {
        obs: vec![0.3, 0.1],
        action: vec![1.0],
        reward: -1.0,
        next_obs: vec![5.0, 5.0],
        terminated: true,
        discount: 0.99,
    };
    let batch = batch_of(&[t]);
    let q_sa = agent.q.q_values(&batch.obs)[1];
    let stats = agent.update(&batch, None);
    assert!(
        (stats.td_errors[0] - (q_sa + 1.0).abs() as f64).abs() < 1e-6,
        "y = r for a terminal state"
    );
}

#[test]
fn repeated_updates_fit_a_fixed_batch_and_the_dueling_head_works() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    for dueling in [false, true] {
        let cfg = DqnConfig {
            dueling,
            target: rl::dqn::TargetUpdate::Hard { period: 1_000_000 },
            ..Default::default()
        };
        let mut agent = Dqn::new(4, 3, cfg, &mut rng);
        let ts: Vec<Transition> = (0..64)
            .map(|i| {
                let x = i as f32 / 64.0;
                Transition {
                    obs: vec![x, 1.0 - x, x * x, 0.5],
                    action: vec![(i % 3) as f32],
                    reward: x,
                    next_obs: vec![0.0; 4],
                    terminated: true,
                    discount: 0.99,
                }
            })
            .collect();
        let batch = batch_of(&ts);
        let first = agent.update(&batch, None).loss;
        let mut last = first;
        for _ in 0..300 {
            last = agent.update(&batch, None).loss;
        }
        assert!(
            last < 0.05 * first,
            "dueling={dueling}: loss {first} -> {last}"
        );
        assert_eq!(agent.q.q_values(&batch.obs).len(), 64 * 3);
    }
}
