//! The linear–quadratic regulator testbed of the ARS paper (Mania et al. 2018, §4.3):
//! x' = A x + B u + w, w ~ N(0, σ_w² I), per-step cost xᵀQx + uᵀRu, reward = −cost.
//!
//! The env also computes the optimum, so tests can compare a learned policy with it: the
//! stabilising solution P of the discrete algebraic Riccati equation
//!   P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA,
//! the optimal gain K = (R + BᵀPB)⁻¹BᵀPA (u = −Kx), the optimal average cost per step
//! J* = σ_w²·tr(P), and the average cost of any stationary gain from its Lyapunov equation
//! Σ = (A − BK)Σ(A − BK)ᵀ + σ_w² I, J(K) = tr((Q + KᵀRK)Σ).
//!
//! Presets: `dean()` is the "Laplacian" system the ARS paper takes from Dean et al. (2017)
//! (A = 1.01 on the diagonal, 0.01 off it, tridiagonal 3×3; B = I; Q = 1e-3·I; R = I); the
//! noise scale σ_w = 1 and the initial-state scale are recalled, not checked against the
//! paper's code, so both are configurable. `random(n, m, seed)` draws a random system.

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::{Accum, Mat, MatRef, Par, Side};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
};

/// An LQR instance, matrices as rows (`a[i][j]` is A_ij); presets [`LqrConfig::dean`] and
/// [`LqrConfig::random`].
#[derive(Clone, Debug)]
pub struct LqrConfig {
    /// Dynamics A, n×n.
    pub a: Vec<Vec<f64>>,
    /// Input matrix B, n×m (m ≥ 1).
    pub b: Vec<Vec<f64>>,
    /// State cost Q, n×n.
    pub q: Vec<Vec<f64>>,
    /// Input cost R, m×m, positive definite.
    pub r: Vec<Vec<f64>>,
    /// Std of each noise component.
    pub noise_std: f64,
    /// Std of each initial-state component.
    pub init_std: f64,
    /// Episode length in steps, reported as truncation (300 in both presets).
    pub horizon: usize,
}

fn eye(n: usize, s: f64) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { s } else { 0.0 }).collect())
        .collect()
}

impl LqrConfig {
    /// The ARS paper's LQR instance (Dean et al.'s 3-state Laplacian system), horizon 300.
    pub fn dean() -> Self {
        let a = vec![
            vec![1.01, 0.01, 0.0],
            vec![0.01, 1.01, 0.01],
            vec![0.0, 0.01, 1.01],
        ];
        LqrConfig {
            a,
            b: eye(3, 1.0),
            q: eye(3, 1e-3),
            r: eye(3, 1.0),
            noise_std: 1.0,
            init_std: 1.0,
            horizon: 300,
        }
    }
    /// A random n-state, m-input system: A with N(0, 1/n) entries rescaled to spectral
    /// radius ≈ `rho` (> 1 makes the open loop unstable), B with N(0, 1/m) entries, Q = I, R = I.
    pub fn random(n: usize, m: usize, rho: f64, seed: u64) -> Self {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut normal = |s: f64| -> f64 {
            let z: f64 = StandardNormal.sample(&mut rng);
            s * z
        };
        let mut a: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..n).map(|_| normal((1.0 / n as f64).sqrt())).collect())
            .collect();
        let b: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..m).map(|_| normal((1.0 / m as f64).sqrt())).collect())
            .collect();
        let radius = spectral_radius(&to_mat(&a));
        a.iter_mut().flatten().for_each(|v| *v *= rho / radius);
        LqrConfig {
            a,
            b,
            q: eye(n, 1.0),
            r: eye(m, 1.0),
            noise_std: 1.0,
            init_std: 1.0,
            horizon: 300,
        }
    }
}

fn to_mat(rows: &[Vec<f64>]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// a·b, sequential (never faer's `*`, which uses the global thread pool).
fn mm(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut c = Mat::zeros(a.nrows(), b.ncols());
    matmul(c.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    c
}

/// Largest |eigenvalue|, by power iteration on (AᵀA)^k's growth: ‖Aᵏ‖^(1/k) for large k.
fn spectral_radius(a: &Mat<f64>) -> f64 {
    let mut p = a.clone();
    let mut log_scale = 0.0;
    let k = 64;
    for _ in 1..k {
        p = mm(p.as_ref(), a.as_ref());
        let s = p.norm_max();
        log_scale += s.ln();
        p = Mat::from_fn(p.nrows(), p.ncols(), |i, j| p[(i, j)] / s);
    }
    ((log_scale + p.norm_max().ln()) / k as f64).exp()
}

/// The optimum of an LQR problem.
#[derive(Clone, Debug)]
pub struct LqrSolution {
    /// Riccati solution P (n×n).
    pub p: Mat<f64>,
    /// Optimal gain K (m×n), u = −Kx.
    pub k: Mat<f64>,
    /// Optimal average cost per step, σ_w²·tr(P).
    pub average_cost: f64,
}

/// The LQR as an [`Env`]: state and observation x (n reals, unbounded), action u (m reals,
/// unbounded, not clipped), reward −(xᵀQx + uᵀRu) of the state before the step, no
/// termination; reset draws x₀ ~ N(0, init_std² I).
pub struct Lqr {
    cfg: LqrConfig,
    a: Mat<f64>,
    b: Mat<f64>,
    q: Mat<f64>,
    r: Mat<f64>,
    x: Vec<f64>,
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

impl Lqr {
    /// Builds the env; it must be reset before the first step. Errors if the shapes are
    /// inconsistent (A not square, B not n×m, Q not n×n, R not m×m), a standard deviation is
    /// negative, or R is not positive definite.
    pub fn new(cfg: LqrConfig) -> Result<Self, EnvError> {
        let n = cfg.a.len();
        let bad = |m: String| {
            Err(EnvError::InvalidConfig {
                env: "LQR".into(),
                message: m,
            })
        };
        if n == 0 || cfg.a.iter().any(|r| r.len() != n) {
            return bad("A must be square and non-empty".into());
        }
        let m = cfg.b.first().map_or(0, |r| r.len());
        if cfg.b.len() != n || m == 0 || cfg.b.iter().any(|r| r.len() != m) {
            return bad(format!("B must be {n}×m with m ≥ 1"));
        }
        if cfg.q.len() != n
            || cfg.q.iter().any(|r| r.len() != n)
            || cfg.r.len() != m
            || cfg.r.iter().any(|r| r.len() != m)
        {
            return bad(format!("Q must be {n}×{n} and R {m}×{m}"));
        }
        if !(cfg.noise_std >= 0.0 && cfg.init_std >= 0.0) {
            return bad("noise_std and init_std must be >= 0".into());
        }
        let (a, b, q, r) = (
            to_mat(&cfg.a),
            to_mat(&cfg.b),
            to_mat(&cfg.q),
            to_mat(&cfg.r),
        );
        if r.llt(Side::Lower).is_err() {
            return bad("R must be positive definite".into());
        }
        let limit = Some(cfg.horizon);
        Ok(Lqr {
            cfg,
            a,
            b,
            q,
            r,
            x: vec![0.0; n],
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(limit),
        })
    }
    /// State dimension n.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Input dimension m.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }

    /// Solves the Riccati equation by value iteration from P = Q until the update is below
    /// 1e-12 relative (fails if it does not converge: (A, B) not stabilisable).
    pub fn solve(&self) -> Result<LqrSolution, EnvError> {
        let (a, b, q, r) = (&self.a, &self.b, &self.q, &self.r);
        let mut p = q.clone();
        for _ in 0..100_000 {
            let Some((next, _)) = riccati_step(a, b, q, r, &p) else {
                break;
            };
            let diff = (&next - &p).norm_max();
            let scale = next.norm_max().max(1e-300);
            p = next;
            if diff <= 1e-12 * scale {
                let Some((_, k)) = riccati_step(a, b, q, r, &p) else {
                    break;
                };
                let average_cost =
                    self.cfg.noise_std.powi(2) * (0..self.n()).map(|i| p[(i, i)]).sum::<f64>();
                return Ok(LqrSolution { p, k, average_cost });
            }
            if !scale.is_finite() {
                break;
            }
        }
        Err(EnvError::InvalidConfig {
            env: "LQR".into(),
            message: "the Riccati iteration did not converge; is (A, B) stabilisable?".into(),
        })
    }

    /// Average cost per step of the stationary policy u = −Kx (K: m×n, row-major), from the
    /// Lyapunov equation; infinite if A − BK is unstable.
    pub fn average_cost_of_gain(&self, k: &[Vec<f64>]) -> f64 {
        let k = to_mat(k);
        let closed = &self.a - mm(self.b.as_ref(), k.as_ref());
        let w = self.cfg.noise_std.powi(2);
        let n = self.n();
        // Σ = Σ_t (A−BK)^t W (A−BK)^tᵀ, summed until it converges
        let mut sigma = Mat::<f64>::zeros(n, n);
        let mut term = Mat::<f64>::from_fn(n, n, |i, j| if i == j { w } else { 0.0 });
        for _ in 0..200_000 {
            sigma += &term;
            term = mm(
                mm(closed.as_ref(), term.as_ref()).as_ref(),
                closed.transpose(),
            );
            let t = term.norm_max();
            if !t.is_finite() || t > 1e12 * (1.0 + sigma.norm_max()) {
                return f64::INFINITY;
            }
            if t <= 1e-15 * sigma.norm_max() {
                let cost_m = &self.q + mm(mm(k.transpose(), self.r.as_ref()).as_ref(), k.as_ref());
                let prod = mm(cost_m.as_ref(), sigma.as_ref());
                return (0..n).map(|i| prod[(i, i)]).sum();
            }
        }
        f64::INFINITY
    }

    /// Expected return (−cost) of one episode under the stationary policy u = −Kx from the
    /// reset distribution x₀ ~ N(0, σ₀² I): −Σ_{t<T} tr((Q + KᵀRK) Σ_t) with Σ₀ = σ₀² I and
    /// Σ_{t+1} = (A − BK) Σ_t (A − BK)ᵀ + σ_w² I.
    pub fn expected_return_of_gain(&self, k: &[Vec<f64>]) -> f64 {
        let k = to_mat(k);
        let closed = &self.a - mm(self.b.as_ref(), k.as_ref());
        let cost_m = &self.q + mm(mm(k.transpose(), self.r.as_ref()).as_ref(), k.as_ref());
        let n = self.n();
        let eye = |s: f64| Mat::<f64>::from_fn(n, n, |i, j| if i == j { s } else { 0.0 });
        let mut sigma = eye(self.cfg.init_std.powi(2));
        let mut cost = 0.0;
        for _ in 0..self.cfg.horizon {
            let prod = mm(cost_m.as_ref(), sigma.as_ref());
            cost += (0..n).map(|i| prod[(i, i)]).sum::<f64>();
            sigma = mm(
                mm(closed.as_ref(), sigma.as_ref()).as_ref(),
                closed.transpose(),
            ) + eye(self.cfg.noise_std.powi(2));
        }
        -cost
    }

    fn cost(&self, x: &[f64], u: &[f64]) -> f64 {
        let quad = |m: &Mat<f64>, v: &[f64]| -> f64 {
            (0..v.len())
                .map(|i| (0..v.len()).map(|j| v[i] * m[(i, j)] * v[j]).sum::<f64>())
                .sum()
        };
        quad(&self.q, x) + quad(&self.r, u)
    }
}

/// One Riccati update: (P', K) with K = (R + BᵀPB)⁻¹BᵀPA; `None` once P has diverged.
fn riccati_step(
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    p: &Mat<f64>,
) -> Option<(Mat<f64>, Mat<f64>)> {
    let pa = mm(p.as_ref(), a.as_ref());
    let pb = mm(p.as_ref(), b.as_ref());
    let s = r + mm(b.transpose(), pb.as_ref());
    let btpa = mm(b.transpose(), pa.as_ref());
    let k = s.llt(Side::Lower).ok()?.solve(&btpa);
    let atpa = mm(a.transpose(), pa.as_ref());
    let atpb = mm(a.transpose(), pb.as_ref());
    let next = q + &atpa - mm(atpb.as_ref(), k.as_ref());
    // keep P exactly symmetric against rounding drift
    let sym = Mat::from_fn(next.nrows(), next.ncols(), |i, j| {
        0.5 * (next[(i, j)] + next[(j, i)])
    });
    Some((sym, k))
}

impl Env for Lqr {
    fn name(&self) -> &str {
        "LQR"
    }
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![f64::NEG_INFINITY; self.n()],
            high: vec![f64::INFINITY; self.n()],
        }
    }
    /// Unbounded: u enters the cost, so there is nothing to clip.
    fn action_space(&self) -> Space {
        Space::Box {
            low: vec![f64::NEG_INFINITY; self.m()],
            high: vec![f64::INFINITY; self.m()],
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        let s = self.cfg.init_std;
        self.x = (0..self.n())
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                s * z
            })
            .collect();
        self.clock.reset();
        self.x.iter().map(|&v| v as f32).collect()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check("LQR")?;
        check_continuous("LQR", action, self.m())?;
        let u = action.to_f64();
        let reward = -self.cost(&self.x, &u);
        let (n, m) = (self.n(), self.m());
        let sd = self.cfg.noise_std;
        let next: Vec<f64> = (0..n)
            .map(|i| {
                let ax: f64 = (0..n).map(|j| self.a[(i, j)] * self.x[j]).sum();
                let bu: f64 = (0..m).map(|j| self.b[(i, j)] * u[j]).sum();
                let z: f64 = StandardNormal.sample(&mut self.rng);
                ax + bu + sd * z
            })
            .collect();
        self.x = next;
        let truncated = self.clock.tick(false);
        Ok(Step {
            obs: self.x.iter().map(|&v| v as f32).collect(),
            reward,
            terminated: false,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        self.x.clone()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state("LQR", state, self.n())?;
        self.x = state.to_vec();
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.cfg.horizon)
    }
    /// The expected episode return of the optimal stationary gain K* (what a static linear
    /// policy can reach; the finite-horizon optimum's time-varying gains do marginally better
    /// near the horizon).
    fn optimal_return(&self) -> Option<f64> {
        let k = self.solve().ok()?.k;
        let rows = (0..k.nrows())
            .map(|i| (0..k.ncols()).map(|j| k[(i, j)]).collect())
            .collect::<Vec<Vec<f64>>>();
        Some(self.expected_return_of_gain(&rows))
    }
}
