//! One IB transition, `IDS.step(delta)` (industrial-benchmark.md §3), in the reference's
//! order and association. Every formula below names its section.

use super::goldstone::{self, Goldstone, MRS};
use super::random::{IbRandom, Role};

/// Shift step size ((MRS/0.9)·100)/GS_SCALE with GS_SCALE = 2·1.5 + 100·0.02 = 5.
pub fn shift_step() -> f64 {
    ((MRS / 0.9) * 100.0) / 5.0
}
/// Convolution weights on the operational-cost history, oldest first (§1, §3.5).
const WEIGHTS: [f64; 10] = [
    0.11111, 0.22222, 0.33333, 0.22222, 0.11111, 0.0, 0.0, 0.0, 0.0, 0.0,
];

/// The complete Markov state plus the outputs of the last step (§2).
#[derive(Clone, Debug, PartialEq)]
pub struct IbState {
    /// Setpoint (load) p ∈ [0, 100]; constant in the stationary mode.
    pub p: f64,
    /// Velocity v ∈ [0, 100], the first steering variable (initially 50).
    pub v: f64,
    /// Gain g ∈ [0, 100], the second steering variable (initially 50).
    pub g: f64,
    /// Shift h ∈ [0, 100], the third steering variable (initially 50).
    pub h: f64,
    /// operational-cost history, `o[0]` the oldest
    pub o: [f64; 10],
    /// Fatigue latent "hidden velocity" ∈ [0, 5] (§3.3).
    pub hv: f64,
    /// Fatigue latent "hidden gain" ∈ [0, 5] (§3.3).
    pub hg: f64,
    /// The goldstone mis-calibration sub-system's state (δ, ψ, φ) (§3.6).
    pub gs: Goldstone,
    /// Length of the current setpoint sequence in steps, 1…99 (variable-setpoint mode, §3.1).
    pub seq_len: i64,
    /// Steps done in the current setpoint sequence.
    pub seq_step: i64,
    /// Setpoint change per step in the current sequence, in (−1, 1) (0 for a flat sequence).
    pub seq_rate: f64,
    /// true until the first step has filled the history
    pub init: bool,
    // outputs of the last step, not read by the next
    /// Effective shift he ∈ [−1.5, 1.5], where the goldstone landscape is evaluated (§3.2).
    pub he: f64,
    /// Effective velocity α ∈ [0, 1] (§3.3).
    pub ve: f64,
    /// Effective gain β ∈ [0, 1] (§3.3).
    pub ge: f64,
    /// Basic fatigue, before the amplification factor (§3.3).
    pub fb: f64,
    /// Fatigue f, observable (§3.3).
    pub f: f64,
    /// Current operational cost, exp(((2p + 2.5g) + 4v)/100) (§3.4).
    pub coc: f64,
    /// Convolved operational cost: the history weighted onto its oldest five entries (§3.5).
    pub oc: f64,
    /// Mis-calibration MC = −R_φ(he), at most 1 (§3.6).
    pub mc: f64,
    /// Consumption c, observable: oc + 25·(1 − MC) plus level-dependent Gaussian noise (§3.7).
    pub c: f64,
    /// Cost 3·f + c (§3.8).
    pub cost: f64,
    /// The classic reward −cost (§3.8), unscaled.
    pub reward: f64,
}

/// `IDS`: the dynamics with their setpoint mode.
#[derive(Clone, Debug)]
pub struct Ids {
    /// The complete Markov state and the last step's outputs.
    pub state: IbState,
    /// True: the setpoint stays fixed (IBGym's only mode); false: it follows random sequences
    /// (§3.1).
    pub stationary: bool,
}

fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

/// The helpers of §3.3, evaluated as written (not simplified).
fn alpha_raw(p: f64, v: f64, g: f64) -> f64 {
    let a = (v + 101.0) - p;
    let b = (g + 1.0) + p;
    (b + 1.0) / a
}
fn beta_raw(p: f64, g: f64) -> f64 {
    1.0 / ((g + 1.0) + p)
}

/// Effective velocity α and effective gain β in [0, 1] (§3.3).
pub fn effective_action(p: f64, v: f64, g: f64) -> (f64, f64) {
    let (amin, amax) = (alpha_raw(p, 100.0, 0.0), alpha_raw(p, 0.0, 100.0));
    let ve = (alpha_raw(p, v, g) - amin) / (amax - amin);
    let (bmin, bmax) = (beta_raw(p, 100.0), beta_raw(p, 0.0));
    let ge = (beta_raw(p, g) - bmin) / (bmax - bmin);
    (ve, ge)
}

impl Ids {
    /// `IDS(p, stationary_p)`: initial values, the sequence draws, then one zero step (§7).
    pub fn new(setpoint: f64, stationary: bool, rng: &mut dyn IbRandom) -> Self {
        let state = IbState {
            p: setpoint,
            v: 50.0,
            g: 50.0,
            h: 50.0,
            o: [0.0; 10],
            hv: 0.0,
            hg: 0.0,
            gs: Goldstone::default(),
            seq_len: 0,
            seq_step: 0,
            seq_rate: 0.0,
            init: true,
            he: 0.0,
            ve: 0.0,
            ge: 0.0,
            fb: 0.0,
            f: 0.0,
            coc: 0.0,
            oc: 0.0,
            mc: 0.0,
            c: 0.0,
            cost: 0.0,
            reward: 0.0,
        };
        let mut ids = Ids { state, stationary };
        ids.new_sequence(rng); // drawn in both modes (§7)
        ids.step([0.0, 0.0, 0.0], rng);
        ids
    }

    /// §3.1 `new_sequence`: length, rate, and a 10 % chance of a flat sequence.
    fn new_sequence(&mut self, rng: &mut dyn IbRandom) {
        let s = &mut self.state;
        s.seq_len = rng.seq_len();
        s.seq_step = 0;
        s.seq_rate = 2.0 * rng.uniform(Role::SeqRateU) - 1.0;
        if rng.uniform(Role::SeqZeroU) < 0.1 {
            s.seq_rate *= 0.0;
        }
    }

    /// One transition with action deltas `delta` (each clipped to [−1, 1]).
    pub fn step(&mut self, delta: [f64; 3], rng: &mut dyn IbRandom) {
        // 1. setpoint (§3.1), variable mode only
        if !self.stationary {
            if self.state.seq_step == self.state.seq_len {
                self.new_sequence(rng);
            }
            let s = &mut self.state;
            let p_new = s.p + s.seq_rate;
            // the reference's `p_new > 100 or p_new < 0` (p_new is never NaN)
            if !(0.0..=100.0).contains(&p_new) && rng.uniform(Role::BounceU) > 0.5 {
                s.seq_rate = -s.seq_rate;
            }
            s.p = clip(p_new, 0.0, 100.0);
            s.seq_step += 1;
        }
        let s = &mut self.state;
        // 2. action (§3.2)
        let d: [f64; 3] = delta.map(|x| clip(x, -1.0, 1.0));
        s.v = clip(s.v + d[0], 0.0, 100.0);
        s.g = clip(s.g + 10.0 * d[1], 0.0, 100.0);
        s.h = clip(s.h + shift_step() * d[2], 0.0, 100.0);
        s.he = clip(((5.0 * s.h) / 100.0 - 0.02 * s.p) - 1.5, -1.5, 1.5);
        // 3. fatigue (§3.3): six unconditional draws in this order
        let (ve, ge) = effective_action(s.p, s.v, s.g);
        s.ve = ve;
        s.ge = ge;
        let e_g = rng.exponential(Role::Eg);
        let e_v = rng.exponential(Role::Ev);
        let u_g = rng.uniform(Role::Ug);
        let u_v = rng.uniform(Role::Uv);
        let b_g = if rng.bernoulli(Role::Bg, clip(ge, 0.001, 0.999)) {
            1.0
        } else {
            0.0
        };
        let b_v = if rng.bernoulli(Role::Bv, clip(ve, 0.001, 0.999)) {
            1.0
        } else {
            0.0
        };
        let mut n_g = 2.0 * (1.0 / (1.0 + (-e_g).exp()) - 0.5);
        let mut n_v = 2.0 * (1.0 / (1.0 + (-e_v).exp()) - 0.5);
        n_g += (((1.0 - n_g) * u_g) * b_g) * ge;
        n_v += (((1.0 - n_v) * u_v) * b_v) * ve;
        let latent = |eff: f64, old: f64, n: f64| {
            if eff <= 0.05 {
                eff
            } else if old >= 1.2 {
                (1.1 * old).min(5.0)
            } else {
                0.9 * old + n / 3.0
            }
        };
        s.hg = latent(ge, s.hg, n_g);
        s.hv = latent(ve, s.hv, n_v);
        let a = if s.hv.max(s.hg) == 5.0 {
            let n_alpha = rng.alpha_normal();
            1.0 / (1.0 + (-n_alpha).exp())
        } else {
            n_v.max(n_g)
        };
        // g² is the C library's pow(g, 2) (§10)
        s.fb =
            (30000.0 / ((5.0 * s.v) + 100.0) - 0.01 * s.g.powf(std::hint::black_box(2.0))).max(0.0);
        s.f = (s.fb * (1.0 + 2.0 * a)) / 3.0;
        // 4. operational cost and its history (§3.4)
        s.coc = (((2.0 * s.p + 2.5 * s.g) + 4.0 * s.v) / 100.0).exp();
        if s.init {
            s.o = [s.coc; 10];
            s.init = false;
        } else {
            s.o.rotate_left(1);
            s.o[9] = s.coc;
        }
        // 5. convolution (§3.5), left to right from 0
        s.oc = s.o.iter().zip(WEIGHTS).fold(0.0, |acc, (o, w)| acc + o * w);
        // 6. goldstone (§3.6)
        s.gs.transition(s.he);
        s.mc = -goldstone::reward(s.gs.phi, s.he);
        // 7. consumption (§3.7)
        let c_hat = s.oc - 25.0 * (s.mc - 1.0);
        let z = rng.std_normal();
        s.c = c_hat - z * (1.0 + 0.005 * c_hat);
        // 8. cost and reward (§3.8)
        s.cost = 3.0 * s.f + 1.0 * s.c;
        s.reward = -s.cost;
    }
}
