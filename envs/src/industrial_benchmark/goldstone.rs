//! The goldstone mis-calibration sub-system (industrial-benchmark.md §3.6).

use std::f64::consts::PI;

/// sin(15°), the max required step.
pub const MRS: f64 = 0.258_819_045_102_520_74;
/// MRS / 2.
pub const SAFE: f64 = 0.129_409_522_551_260_37;
const STEPS: i32 = 6; // 24 angle steps / 4
const ALPHA_N: f64 = 0.584_906_632_402_935_3;
const BETA_N: f64 = 0.292_453_316_201_467_64;
const KAPPA: f64 = -0.636_765_687_358_596;
/// The NLGP minimum radius for φ = −6..6, the reference's own values (its Cephes `cbrt`
/// differs from glibc's by one ulp for φ = ±6; §10 says to hard-code them).
const MIN_RADIUS: [f64; 13] = [
    -1.204_892_996_301_348,
    -1.199_331_872_391_944_4,
    -1.182_627_490_723_607_2,
    -1.154_700_538_379_251_5,
    -1.115_355_071_650_410_6,
    -1.064_138_980_767_423,
    1.0,
    1.064_138_980_767_423,
    1.115_355_071_650_410_6,
    1.154_700_538_379_251_5,
    1.182_627_490_723_607_2,
    1.199_331_872_391_944_2,
    1.204_892_996_301_348,
];

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// (δ, ψ, φ): domain, response, direction index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Goldstone {
    /// Domain δ ∈ {−1, +1}: the side of the safe zone last visited (initially +1).
    pub domain: i32,
    /// System response ψ: +1 advantageous, −1 disadvantageous (initially +1).
    pub response: i32,
    /// Direction index φ ∈ −6..=6, selecting the penalty landscape R_φ (initially 0).
    pub phi: i32,
}

impl Default for Goldstone {
    fn default() -> Self {
        Goldstone {
            domain: 1,
            response: 1,
            phi: 0,
        }
    }
}

impl Goldstone {
    /// One transition at position x = he, steps (0)–(5) of §3.6.
    pub fn transition(&mut self, x: f64) {
        let old_domain = self.domain;
        if x.abs() > SAFE {
            self.domain = sign(x) as i32;
        }
        if self.domain != old_domain {
            self.response = 1;
        }
        if x.abs() <= SAFE {
            self.phi -= sign(self.phi as f64) as i32;
        } else if self.phi == -self.domain * STEPS {
            // at the edge in the domain's direction: unchanged
        } else {
            self.phi += self.response * sign(x) as i32;
        }
        if self.phi.abs() >= STEPS {
            self.response = -1;
            // reflection into [−6, 6] with the floored modulo
            self.phi = 2 * STEPS - (self.phi + 4 * STEPS).rem_euclid(4 * STEPS);
        }
        if self.phi == 0 && x.abs() <= SAFE {
            *self = Goldstone::default();
        }
    }
}

/// The penalty function R_φ at position x (§3.6); MC = −R.
pub fn reward(phi: i32, x: f64) -> f64 {
    let ang = ((phi as f64 * 2.0) * PI) / 24.0;
    let ang = ang.rem_euclid(2.0 * PI);
    let mut opt = ang.sin().abs().max(MRS);
    if ang >= PI {
        opt = -opt;
    }
    let min = MIN_RADIUS[(phi + STEPS) as usize];
    let (o, m) = (opt.abs(), min.abs());
    let r = if x.abs() <= o {
        (x * m) / o
    } else {
        let e = (2.0 - o) / (2.0 - m);
        let s = (2.0 - m) / (2.0 - o).powf(e);
        sign(x) * (m + s * (x.abs() - o).powf(e))
    };
    let r2 = r * r;
    (-ALPHA_N * r2 + BETA_N * (r2 * r2)) + (KAPPA * ang.sin()) * r
}
