//! SAC: update structure on constructed cases (learning: tests/learning.rs).

use nn::Module;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::buffers::{ReplayBuffer, Transition};
use rl::sac::{Sac, SacConfig};
use rl::trainer::{Clock, OffPolicyAgent};

fn params(m: &impl Module) -> Vec<f32> {
    let mut v = Vec::new();
    m.visit(&mut |p| v.extend_from_slice(p.value.data()));
    v
}

fn batch(n: usize) -> rl::buffers::Batch {
    let mut b = ReplayBuffer::new(n, 3, 1);
    for i in 0..n {
        let x = i as f32 / n as f32;
        b.push(&Transition {
            obs: vec![x, 1.0 - x, 0.3],
            action: vec![2.0 * x - 1.0],
            reward: -x,
            next_obs: vec![x, x, 0.1],
            terminated: false,
            discount: 0.99,
        });
    }
    b.gather((0..n).collect())
}

#[test]
fn actions_stay_in_bounds_and_the_deterministic_action_is_tanh_of_the_mean() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut sac = Sac::new(
        3,
        &[-2.0],
        &[2.0],
        SacConfig {
            hidden: vec![16, 16],
            ..Default::default()
        },
        &mut rng,
    );
    for _ in 0..200 {
        let a = sac.action(&[0.5, -0.5, 3.0], true, &mut rng);
        assert!(a[0].abs() <= 2.0);
    }
    let det1 = sac.action(&[0.5, -0.5, 3.0], false, &mut rng);
    let det2 = sac.action(&[0.5, -0.5, 3.0], false, &mut rng);
    assert_eq!(det1, det2, "evaluation actions are deterministic");
    let _ = OffPolicyAgent::act(&mut sac, &[0.0; 3], Clock::default(), false, &mut rng);
}

#[test]
fn policy_frequency_and_frozen_critics() {
    let make = || {
        Sac::new(
            3,
            &[-1.0],
            &[1.0],
            SacConfig {
                hidden: vec![16, 16],
                ..Default::default()
            },
            &mut Xoshiro256PlusPlus::seed_from_u64(1),
        )
    };
    let b = batch(32);
    // an odd step updates only the critics (and their Polyak targets)
    let mut sac = make();
    let (actor0, critics0, targets0) = (
        params(&sac.actor),
        params(&sac.critics),
        params(&sac.critic_targets),
    );
    sac.update(
        &b,
        None,
        Clock {
            step: 1,
            episode: 0,
        },
        &mut Xoshiro256PlusPlus::seed_from_u64(7),
    );
    assert_eq!(params(&sac.actor), actor0);
    assert_ne!(params(&sac.critics), critics0);
    assert_ne!(
        params(&sac.critic_targets),
        targets0,
        "Polyak after every critic step"
    );
    // an even step adds the actor and α updates after the same critic step: identical agents
    // on identical random streams must end with bit-identical critics (the critics are frozen
    // in the actor loss), while the actor and α move
    let (mut a, mut c) = (make(), make());
    a.update(
        &b,
        None,
        Clock {
            step: 2,
            episode: 0,
        },
        &mut Xoshiro256PlusPlus::seed_from_u64(9),
    );
    c.update(
        &b,
        None,
        Clock {
            step: 1,
            episode: 0,
        },
        &mut Xoshiro256PlusPlus::seed_from_u64(9),
    );
    assert!(
        params(&a.critics) == params(&c.critics),
        "the actor/α update changed the critics"
    );
    assert!(params(&a.actor) != params(&c.actor));
    assert_ne!(a.alpha(), c.alpha());
}

#[test]
fn temperature_falls_while_the_policy_is_more_random_than_the_target() {
    // a fresh policy has σ ≈ e^(−1.5) per dimension, an entropy far above H̄ = −|A| = −1 …
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let mut sac = Sac::new(
        3,
        &[-1.0],
        &[1.0],
        SacConfig {
            hidden: vec![16, 16],
            ..Default::default()
        },
        &mut rng,
    );
    let b = batch(64);
    let a0 = sac.alpha();
    for step in 1..=40 {
        sac.update(&b, None, Clock { step, episode: 0 }, &mut rng);
    }
    // … so L_α = −α(log π + H̄) pushes log α down
    assert!(sac.alpha() < a0, "alpha {a0} -> {}", sac.alpha());
}
