//! Return-map (Poincaré-map) analysis of a periodic gait, as Tedrake, Zhang & Seung (2004)
//! report it (algorithms.md §17): fit the linear map
//!
//! ```text
//! x̂(n+1) − x̂* = A (x̂(n) − x̂*)
//! ```
//!
//! by least squares to one-step transitions from many perturbed initial conditions, and read
//! the convergence to the limit cycle off A's eigenvalues (the largest modulus governs it;
//! below 1 is stable). [`fixed_point`] finds x̂* of a closed-loop map; [`analyse`] does all of
//! it for any map given as a function, and [`linearise`] reads the eigenvalues off the map's
//! Jacobian at x̂* instead (Morimoto et al.'s analysis of their learned model), so every walker
//! (the compass gait, Morimoto's learned model) is analysed the same way.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;

/// A closed-loop return map: the next section state, or `None` if the walker falls.
pub type ReturnMap<'a> = dyn Fn(&[f64]) -> Option<Vec<f64>> + 'a;

/// The least-squares A of x′ − x* = A (x − x*) over `samples` (x, x′): A = (ΔX′ᵀ ΔX)(ΔXᵀ ΔX)⁻¹,
/// row-major n × n. Errors when the deviations do not span every direction.
pub fn fit_linear_map(
    fixed_point: &[f64],
    samples: &[(Vec<f64>, Vec<f64>)],
) -> Result<Vec<f64>, RlError> {
    let n = fixed_point.len();
    // normal equations: (ΔXᵀΔX) Aᵀ = ΔXᵀ ΔX′, n small (the section state)
    let mut gram = vec![0.0; n * n];
    let mut cross = vec![0.0; n * n];
    for (x, next) in samples {
        let dx: Vec<f64> = x.iter().zip(fixed_point).map(|(a, b)| a - b).collect();
        let dy: Vec<f64> = next.iter().zip(fixed_point).map(|(a, b)| a - b).collect();
        for i in 0..n {
            for j in 0..n {
                gram[i * n + j] += dx[i] * dx[j];
                cross[i * n + j] += dx[i] * dy[j];
            }
        }
    }
    let a_t = solve(gram, cross, n).ok_or_else(|| {
        RlError::config(format!(
            "return map: {} samples do not span the {n}-dimensional section",
            samples.len()
        ))
    })?;
    // a_t is Aᵀ
    Ok((0..n * n).map(|k| a_t[(k % n) * n + k / n]).collect())
}

/// Solves G X = B for X (G n × n, B and X n × m, row-major, m = |B|/n) by Gauss–Jordan
/// elimination with partial pivoting.
fn solve(mut g: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    let m = b.len() / n;
    let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for col in 0..n {
        let pivot =
            (col..n).max_by(|&i, &j| g[i * n + col].abs().total_cmp(&g[j * n + col].abs()))?;
        if g[pivot * n + col].abs() <= 1e-14 * scale {
            return None;
        }
        for k in 0..n {
            g.swap(col * n + k, pivot * n + k);
        }
        for k in 0..m {
            b.swap(col * m + k, pivot * m + k);
        }
        for row in 0..n {
            if row == col {
                continue;
            }
            let f = g[row * n + col] / g[col * n + col];
            for k in 0..n {
                g[row * n + k] -= f * g[col * n + k];
            }
            for k in 0..m {
                b[row * m + k] -= f * b[col * m + k];
            }
        }
    }
    Some((0..n * m).map(|k| b[k] / g[(k / m) * n + k / m]).collect())
}

/// The eigenvalues (re, im) of the row-major n × n matrix `a`, largest modulus first.
pub fn eigenvalues(a: &[f64], n: usize) -> Result<Vec<(f64, f64)>, RlError> {
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
    let mut ev: Vec<(f64, f64)> = m
        .eigenvalues()
        .map_err(|e| RlError::config(format!("eigenvalues: {e:?}")))?
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    ev.sort_by(|a, b| {
        b.0.hypot(b.1)
            .total_cmp(&a.0.hypot(a.1))
            .then(b.1.total_cmp(&a.1))
    });
    Ok(ev)
}

/// The fixed point of `map` near `guess`: up to `settle` iterations of the map (a stable
/// gait attracts; the iterate of smallest residual is kept, as an unstable map's run away),
/// then Newton's method with the central-difference [`jacobian`] (steps `h`); `None` if no
/// point has max |map(x) − x| < `tolerance` (a policy acting on f32 observations makes the
/// map piecewise constant at ~1e-7, so Newton stalls there).
pub fn fixed_point(
    map: &ReturnMap,
    guess: &[f64],
    settle: usize,
    tolerance: f64,
    h: &[f64],
) -> Option<Vec<f64>> {
    let n = guess.len();
    let residual_of = |x: &[f64]| -> Option<(Vec<f64>, f64)> {
        let r: Vec<f64> = map(x)?.iter().zip(x).map(|(f, x)| f - x).collect();
        let norm = r.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        norm.is_finite().then_some((r, norm))
    };
    let mut norm = residual_of(guess)?.1;
    let mut best = (guess.to_vec(), norm);
    let mut x = guess.to_vec();
    for _ in 0..settle {
        if norm < tolerance {
            break;
        }
        let Some(next) = map(&x) else { break };
        let Some((_, m)) = residual_of(&next) else {
            break;
        };
        (x, norm) = (next, m);
        if norm < best.1 {
            best = (x.clone(), norm);
        }
    }
    (x, norm) = best.clone();
    let mut residual = residual_of(&x)?.0;
    for _ in 0..30 {
        if norm < 1e-13 {
            break;
        }
        // (J − I) Δ = −r
        let Some(mut jac) = jacobian(map, &x, h) else {
            break;
        };
        for i in 0..n {
            jac[i * n + i] -= 1.0;
        }
        let rhs: Vec<f64> = residual.iter().map(|r| -r).collect();
        let Some(delta) = solve(jac, rhs, n) else {
            break;
        };
        for (x, d) in x.iter_mut().zip(&delta) {
            *x += d;
        }
        let Some((r, m)) = residual_of(&x) else {
            break;
        };
        (residual, norm) = (r, m);
        if norm < best.1 {
            best = (x.clone(), norm);
        }
    }
    (best.1 < tolerance).then_some(best.0)
}

/// The Jacobian of `map` at `x` by central differences with step `h[j]` along component j
/// (row-major), `None` if a probe falls.
pub fn jacobian(map: &ReturnMap, x: &[f64], h: &[f64]) -> Option<Vec<f64>> {
    let n = x.len();
    let mut jac = vec![0.0; n * n];
    for j in 0..n {
        let (mut plus, mut minus) = (x.to_vec(), x.to_vec());
        plus[j] += h[j];
        minus[j] -= h[j];
        let (fp, fm) = (map(&plus)?, map(&minus)?);
        for i in 0..n {
            jac[i * n + j] = (fp[i] - fm[i]) / (2.0 * h[j]);
        }
    }
    Some(jac)
}

/// A map linearised at its fixed point (what Morimoto et al. report of their learned map).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Linearisation {
    /// x*.
    pub fixed_point: Vec<f64>,
    /// max |map(x*) − x*|.
    pub residual: f64,
    /// ∂map/∂x at x*, row-major (central differences).
    pub jacobian: Vec<f64>,
    /// Its eigenvalues (re, im), largest modulus first.
    pub eigenvalues: Vec<(f64, f64)>,
    /// The largest modulus: below 1, the cycle is locally stable.
    pub largest_modulus: f64,
}

/// [`fixed_point`], then the [`jacobian`] there and its [`eigenvalues`].
pub fn linearise(
    map: &ReturnMap,
    guess: &[f64],
    settle: usize,
    tolerance: f64,
    h: &[f64],
) -> Option<Linearisation> {
    let x = fixed_point(map, guess, settle, tolerance, h)?;
    let residual = map(&x)?
        .iter()
        .zip(&x)
        .fold(0.0f64, |m, (f, x)| m.max((f - x).abs()));
    let jacobian = jacobian(map, &x, h)?;
    let eigenvalues = eigenvalues(&jacobian, x.len()).ok()?;
    Some(Linearisation {
        largest_modulus: eigenvalues[0].0.hypot(eigenvalues[0].1),
        fixed_point: x,
        residual,
        jacobian,
        eigenvalues,
    })
}

/// What [`analyse`] reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReturnMapFit {
    /// x̂*, the closed-loop map's fixed point.
    pub fixed_point: Vec<f64>,
    /// The least-squares A, row-major.
    pub a: Vec<f64>,
    /// A's eigenvalues (re, im), largest modulus first.
    pub eigenvalues: Vec<(f64, f64)>,
    /// The largest eigenvalue modulus.
    pub largest_modulus: f64,
    /// Transitions the fit used (perturbed starts that did not fall).
    pub trials: usize,
}

/// Tedrake's analysis of `map`: its fixed point near `guess` (to `tolerance`, see
/// [`fixed_point`]), then A fitted to `trials` one-step transitions from x̂* + U(±`scale`ᵢ)
/// (seeded by `seed`).
pub fn analyse(
    map: &ReturnMap,
    guess: &[f64],
    scale: &[f64],
    trials: usize,
    seed: u64,
    tolerance: f64,
) -> Result<ReturnMapFit, RlError> {
    let x_star = fixed_point(map, guess, 50, tolerance, &vec![1e-6; guess.len()])
        .ok_or_else(|| RlError::config("return map: no fixed point near the guess (the closed loop falls or does not converge)"))?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut samples = Vec::with_capacity(trials);
    for _ in 0..trials {
        let x: Vec<f64> = x_star
            .iter()
            .zip(scale)
            .map(|(x, s)| x + rng.random_range(-1.0..1.0) * s)
            .collect();
        if let Some(next) = map(&x) {
            samples.push((x, next));
        }
    }
    let n = x_star.len();
    let a = fit_linear_map(&x_star, &samples)?;
    let eigenvalues = eigenvalues(&a, n)?;
    Ok(ReturnMapFit {
        largest_modulus: eigenvalues[0].0.hypot(eigenvalues[0].1),
        fixed_point: x_star,
        a,
        eigenvalues,
        trials: samples.len(),
    })
}
