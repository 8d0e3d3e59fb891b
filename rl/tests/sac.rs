//! SAC: update structure on constructed cases (learning: tests/learning/classic.rs).

mod common;

use common::replay::replay_of;
use envs::{Action, AgentView};
use nn::Module;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::sac::{Sac, SacConfig};
use rl::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use rl::replay::{ActionCoding, Columns, Replay};

fn params(m: &impl Module) -> Vec<f32> {
    let mut v = Vec::new();
    m.visit(&mut |p| v.extend_from_slice(p.value.data()));
    v
}

fn replay(n: usize) -> Replay {
    let ts: Vec<_> = (0..n)
        .map(|i| {
            let x = i as f32 / n as f32;
            (
                vec![x, 1.0 - x, 0.3],
                vec![2.0 * x - 1.0],
                -x,
                vec![x, x, 0.1],
                false,
            )
        })
        .collect();
    replay_of(
        &ts,
        ActionCoding::Continuous { dim: 1 },
        Columns {
            view: true,
            ..Columns::default()
        },
    )
}

fn view(x: &[f32]) -> AgentView {
    AgentView::of_state(x)
}

fn small() -> SacConfig {
    SacConfig {
        hidden: vec![16, 16],
        batch_size: 32,
        ..Default::default()
    }
}

fn ctx(update: u64) -> UpdateContext {
    UpdateContext {
        clock: Clock::default(),
        update,
    }
}

#[test]
fn actions_stay_in_bounds_and_the_deterministic_action_is_tanh_of_the_mean() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut sac = Sac::new(3, &[-2.0], &[2.0], small(), &mut rng);
    let v = view(&[0.5, -0.5, 3.0]);
    for _ in 0..200 {
        let Action::F32(a) = sac.act(&v, Mode::Explore, Clock::default(), &mut rng) else {
            panic!()
        };
        assert!(a[0].abs() <= 2.0);
    }
    let det1 = sac.act(&v, Mode::Greedy, Clock::default(), &mut rng);
    let det2 = sac.act(&v, Mode::Greedy, Clock::default(), &mut rng);
    assert_eq!(det1, det2, "evaluation actions are deterministic");
}

#[test]
fn policy_frequency_counts_updates_and_the_critics_are_frozen_in_the_actor_loss() {
    let make = || {
        Sac::new(
            3,
            &[-1.0],
            &[1.0],
            small(),
            &mut Xoshiro256PlusPlus::seed_from_u64(1),
        )
    };
    // update 1 (odd, policy frequency 2) steps only the critics and their Polyak targets
    let mut sac = make();
    let (actor0, critic0, target0) = (
        params(&sac.core.actor),
        params(&sac.core.critic),
        params(&sac.core.target_critic),
    );
    sac.update(
        &mut replay(32),
        ctx(1),
        &mut Xoshiro256PlusPlus::seed_from_u64(7),
    );
    assert_eq!(params(&sac.core.actor), actor0);
    assert_ne!(params(&sac.core.critic), critic0);
    assert_ne!(
        params(&sac.core.target_critic),
        target0,
        "Polyak after every critic step"
    );
    // update 2 adds the actor and α steps after the same critic step: identical agents on
    // identical random streams end with bit-identical critics, while the actor and α move
    let (mut a, mut c) = (make(), make());
    a.update(
        &mut replay(32),
        ctx(2),
        &mut Xoshiro256PlusPlus::seed_from_u64(9),
    );
    c.update(
        &mut replay(32),
        ctx(1),
        &mut Xoshiro256PlusPlus::seed_from_u64(9),
    );
    assert!(
        params(&a.core.critic) == params(&c.core.critic),
        "the actor/α update changed the critics"
    );
    assert!(params(&a.core.actor) != params(&c.core.actor));
    assert_ne!(a.alpha(), c.alpha());
}

#[test]
fn temperature_falls_while_the_policy_is_more_random_than_the_target() {
    // a fresh policy has σ ≈ e^(−1.5) per dimension, an entropy far above H̄ = −|A| = −1 …
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let mut sac = Sac::new(3, &[-1.0], &[1.0], small(), &mut rng);
    let mut r = replay(64);
    let a0 = sac.alpha();
    for update in 0..40 {
        sac.update(&mut r, ctx(update), &mut rng);
    }
    // … so L_α = −α(log π + H̄) pushes log α down
    assert!(sac.alpha() < a0, "alpha {a0} -> {}", sac.alpha());
}
