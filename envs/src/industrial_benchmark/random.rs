//! The IB's random source, injectable (industrial-benchmark.md §8–§9): one method per draw
//! role, called in the reference's order. `SeededIbRandom` draws the same distributions from
//! our own generator; `ReplayIbRandom` feeds back the draws logged by the Python reference,
//! which reproduces its episodes exactly.

use std::collections::VecDeque;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Exp1, StandardNormal};

/// The roles of §8, in the data's names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Length of a new setpoint sequence (§3.1).
    SeqLen,
    /// Uniform draw giving a new sequence's rate 2u − 1.
    SeqRateU,
    /// Uniform draw making a new sequence flat when < 0.1.
    SeqZeroU,
    /// Uniform draw reversing the setpoint's direction at a bound when > 0.5.
    BounceU,
    /// Exponential base noise of the gain's fatigue (§3.3).
    Eg,
    /// Exponential base noise of the velocity's fatigue.
    Ev,
    /// Uniform size of a gain-fatigue spike.
    Ug,
    /// Uniform size of a velocity-fatigue spike.
    Uv,
    /// Bernoulli(β) deciding whether the gain's fatigue spikes.
    Bg,
    /// Bernoulli(α) deciding whether the velocity's fatigue spikes.
    Bv,
    /// N(2.4, 0.4²) amplification draw, taken only when a latent sticks at 5.
    AlphaN,
    /// N(0, 1) consumption noise, the last draw of a step (§3.7).
    Cz,
}

impl Role {
    /// The role's name in the reference data, e.g. `seq_rate_u`.
    pub fn name(self) -> &'static str {
        match self {
            Role::SeqLen => "seq_len",
            Role::SeqRateU => "seq_rate_u",
            Role::SeqZeroU => "seq_zero_u",
            Role::BounceU => "bounce_u",
            Role::Eg => "e_g",
            Role::Ev => "e_v",
            Role::Ug => "u_g",
            Role::Uv => "u_v",
            Role::Bg => "b_g",
            Role::Bv => "b_v",
            Role::AlphaN => "alpha_n",
            Role::Cz => "c_z",
        }
    }
    /// The role with the reference-data name `s`; `None` for an unknown name.
    pub fn from_name(s: &str) -> Option<Role> {
        [
            Role::SeqLen,
            Role::SeqRateU,
            Role::SeqZeroU,
            Role::BounceU,
            Role::Eg,
            Role::Ev,
            Role::Ug,
            Role::Uv,
            Role::Bg,
            Role::Bv,
            Role::AlphaN,
            Role::Cz,
        ]
        .into_iter()
        .find(|r| r.name() == s)
    }
}

/// A source of the IB's random numbers.
pub trait IbRandom: Send {
    /// A uniform integer in 1..=99 (`randint(1, 100)`).
    fn seq_len(&mut self) -> i64;
    /// U[0, 1) for the roles seq_rate_u, seq_zero_u, bounce_u, u_g, u_v.
    fn uniform(&mut self, role: Role) -> f64;
    /// `exponential(0.1)`: scale (mean) 0.1, for e_g and e_v.
    fn exponential(&mut self, role: Role) -> f64;
    /// Bernoulli(p) for b_g and b_v.
    fn bernoulli(&mut self, role: Role, p: f64) -> bool;
    /// N(2.4, 0.4²), the amplification draw.
    fn alpha_normal(&mut self) -> f64;
    /// N(0, 1), the consumption noise.
    fn std_normal(&mut self) -> f64;
}

/// The IB's distributions from a seeded Xoshiro256++ (not NumPy's stream: statistics match
/// the reference, individual draws do not).
pub struct SeededIbRandom(Xoshiro256PlusPlus);

impl SeededIbRandom {
    /// A source seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SeededIbRandom(Xoshiro256PlusPlus::seed_from_u64(seed))
    }
}

impl IbRandom for SeededIbRandom {
    fn seq_len(&mut self) -> i64 {
        self.0.random_range(1..100)
    }
    fn uniform(&mut self, _: Role) -> f64 {
        self.0.random::<f64>()
    }
    fn exponential(&mut self, _: Role) -> f64 {
        let e: f64 = Exp1.sample(&mut self.0);
        0.1 * e
    }
    fn bernoulli(&mut self, _: Role, p: f64) -> bool {
        self.0.random::<f64>() < p
    }
    fn alpha_normal(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.0);
        2.4 + 0.4 * z
    }
    fn std_normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }
}

/// Replays logged draws `(role, value)` in order. A draw of the wrong role, or one past the
/// end, panics with what was expected: the replay has diverged from the reference, which is
/// a bug in the dynamics the test must report.
pub struct ReplayIbRandom {
    draws: VecDeque<(Role, f64)>,
}

impl ReplayIbRandom {
    /// A replay of `draws`, consumed in order.
    pub fn new(draws: impl IntoIterator<Item = (Role, f64)>) -> Self {
        ReplayIbRandom {
            draws: draws.into_iter().collect(),
        }
    }
    /// Appends the draws of the next step.
    pub fn extend(&mut self, draws: impl IntoIterator<Item = (Role, f64)>) {
        self.draws.extend(draws);
    }
    /// Logged draws not consumed yet (0 after a step that used exactly its own).
    pub fn remaining(&self) -> usize {
        self.draws.len()
    }
    #[track_caller]
    fn next(&mut self, role: Role) -> f64 {
        match self.draws.pop_front() {
            Some((r, v)) if r == role => v,
            Some((r, _)) => panic!(
                "IB replay: the dynamics asked for `{}` but the log has `{}` next",
                role.name(),
                r.name()
            ),
            None => panic!(
                "IB replay: the dynamics asked for `{}` but the log is exhausted",
                role.name()
            ),
        }
    }
}

impl IbRandom for ReplayIbRandom {
    fn seq_len(&mut self) -> i64 {
        self.next(Role::SeqLen) as i64
    }
    fn uniform(&mut self, role: Role) -> f64 {
        self.next(role)
    }
    fn exponential(&mut self, role: Role) -> f64 {
        self.next(role)
    }
    fn bernoulli(&mut self, role: Role, _: f64) -> bool {
        self.next(role) != 0.0
    }
    fn alpha_normal(&mut self) -> f64 {
        self.next(Role::AlphaN)
    }
    fn std_normal(&mut self) -> f64 {
        self.next(Role::Cz)
    }
}
