//! Contacts and joint limits (walkers.md §5): MuJoCo's soft constraints reduced to the plane.
//!
//! Collision: each capsule end sphere against the floor, a contact when dist = E_z − r is below
//! the pair margin (capsule margin + floor margin), at p = (E_x, dist/2), normal +z.
//! Rows, in this order: joint limits (J = ±e_k), then four rows per contact (the pyramidal
//! cone with condim 3: J_n ± μ J_t and the two out-of-plane edges, J_n twice).
//! Row parameters (§5.3): impedance d from solimp, K = 1/(d_w² τ_c² ζ²), B = 2/(d_w τ_c),
//! aref = −B J v − K d (pos − margin), regulariser R from the constant inverse weights.
//! The forces solve min_{f ≥ 0} ½ fᵀ(A + R)f + fᵀ(J a_0 − aref), A = J M⁻¹ Jᵀ (§5.4), and
//! a = a_0 + M⁻¹ Jᵀ f — by MuJoCo's primal Newton method (the default: a few nv × nv solves,
//! exact once the active set settles) or by projected Gauss–Seidel on the dual (the
//! reference path; both match MuJoCo's snapshots).

use super::dynamics::{Kinematics, SpdFactor};
use super::model::{Model, Solver};

/// What a constraint row constrains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RowKind {
    /// A joint limit on `dof`, its upper side if `upper`.
    Limit {
        /// The limited dof (an index into [`Model::dofs`](super::Model::dofs)).
        dof: usize,
        /// True for the upper side of the range (J = −e_k), false for the lower (J = +e_k).
        upper: bool,
    },
    /// Edge `edge` (0..4) of the pyramid of the contact of `capsule`'s end `end` (0 = a, 1 = b).
    Contact {
        /// Index of the capsule in [`Model::capsules`](super::Model::capsules).
        capsule: usize,
        /// Which end sphere touches: 0 = `a`, 1 = `b`.
        end: usize,
        /// Pyramid edge 0..4: J_n + μ J_t, J_n − μ J_t, then the two out-of-plane edges (J_n).
        edge: usize,
    },
}

/// One constraint row with MuJoCo's parameters (efc_* in its data).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// What the row constrains.
    pub kind: RowKind,
    /// 1 × nv Jacobian.
    pub jac: Vec<f64>,
    /// Signed distance: q_k − lo or hi − q_k for a limit, E_z − r above the floor for a contact.
    pub pos: f64,
    /// Distance below which the row is active: 0 for limits, the pair margin for contacts.
    pub margin: f64,
    /// Impedance d.
    pub imp: f64,
    /// Reference stiffness K = 1/(d_w² τ_c² ζ²) (§5.3).
    pub k: f64,
    /// Reference damping B = 2/(d_w τ_c) (§5.3).
    pub b: f64,
    /// J v.
    pub vel: f64,
    /// Reference acceleration aref = −B·(J v) − K·d·(pos − margin).
    pub aref: f64,
    /// Regulariser R of the row (§5.3): (1 − d)/d·w_k for limits, the pyramidal 2μ²R₀ for
    /// contacts.
    pub r: f64,
    /// Friction coefficient (contacts; 0 for limits).
    pub mu: f64,
}

/// MuJoCo's constant inverse weights at qpos0 (§2), used by the regulariser only.
#[derive(Clone, Debug, PartialEq)]
pub struct InverseWeights {
    /// W_b = (J_cb,x M₀⁻¹ J_cb,xᵀ + J_cb,z M₀⁻¹ J_cb,zᵀ) / 3 per body.
    pub body: Vec<f64>,
    /// w_k = (M₀⁻¹)_kk per dof.
    pub dof: Vec<f64>,
}

/// The impedance d(x) of a solimp (d_0, d_w, width, mid, p) at violation |pos − margin| (§5.3).
fn impedance(solimp: [f64; 5], violation: f64) -> f64 {
    let clamp = |v: f64| v.clamp(1e-4, 0.9999);
    let (d0, dw, width, mid, p) = (
        clamp(solimp[0]),
        clamp(solimp[1]),
        solimp[2].max(0.0),
        clamp(solimp[3]),
        solimp[4].max(1.0),
    );
    if d0 == dw || width <= 1e-15 {
        return 0.5 * (d0 + dw);
    }
    let x = violation.abs() / width;
    if x >= 1.0 {
        return dw;
    }
    if x <= 0.0 {
        return d0;
    }
    let y = if p == 1.0 {
        x
    } else if x <= mid {
        x.powf(p) / mid.powf(p - 1.0)
    } else {
        1.0 - (1.0 - x).powf(p) / (1.0 - mid).powf(p - 1.0)
    };
    d0 + y * (dw - d0)
}

impl Model {
    /// The constant inverse weights at the reference pose.
    pub fn inverse_weights(&self) -> InverseWeights {
        let nv = self.nv();
        let m0 = SpdFactor::new(&self.mass_matrix(&self.qpos0));
        let kin = self.kinematics(&self.qpos0);
        // M₀⁻¹ column by column
        let unit: Vec<Vec<f64>> = (0..nv)
            .map(|k| (0..nv).map(|i| if i == k { 1.0 } else { 0.0 }).collect())
            .collect();
        let inv_cols = m0.solve_many(&unit.iter().map(|e| e.as_slice()).collect::<Vec<_>>());
        let quad = |row: &[f64]| -> f64 {
            (0..nv)
                .map(|i| {
                    (0..nv)
                        .map(|j| row[i] * inv_cols[j][i] * row[j])
                        .sum::<f64>()
                })
                .sum()
        };
        let body = (0..self.bodies.len())
            .map(|b| {
                let jc = self.point_jacobian(&kin, b, kin.com[b]);
                let (jx, jz): (Vec<f64>, Vec<f64>) = jc.iter().map(|c| (c[0], c[1])).unzip();
                (quad(&jx) + quad(&jz)) / 3.0
            })
            .collect();
        let dof = (0..nv).map(|k| inv_cols[k][k]).collect();
        InverseWeights { body, dof }
    }

    /// The active constraint rows at (q, v): joint limits, then contacts (§5.1–5.3).
    pub fn constraint_rows(&self, q: &[f64], v: &[f64], inv: &InverseWeights) -> Vec<Row> {
        self.constraint_rows_at(&self.kinematics(q), q, v, inv)
    }

    /// The rows with the poses `kin` of q already computed.
    pub fn constraint_rows_at(
        &self,
        kin: &Kinematics,
        q: &[f64],
        v: &[f64],
        inv: &InverseWeights,
    ) -> Vec<Row> {
        let nv = self.nv();
        let tau_c_min = 2.0 * self.timestep; // MuJoCo's "refsafe"
        let finish = |kind,
                      jac: Vec<f64>,
                      pos,
                      margin,
                      solref: [f64; 2],
                      solimp,
                      r_of: &dyn Fn(f64) -> f64,
                      mu| {
            let d = impedance(solimp, pos - margin);
            let dw = solimp[1].clamp(1e-4, 0.9999);
            let tau_c = solref[0].max(tau_c_min);
            let zeta = solref[1];
            let k = 1.0 / (dw * dw * tau_c * tau_c * zeta * zeta);
            let b = 2.0 / (dw * tau_c);
            let vel: f64 = jac.iter().zip(v).map(|(j, v)| j * v).sum();
            Row {
                kind,
                jac,
                pos,
                margin,
                imp: d,
                k,
                b,
                vel,
                aref: -b * vel - k * d * (pos - margin),
                r: r_of(d),
                mu,
            }
        };
        let mut rows = Vec::new();
        for (k, dof) in self.dofs.iter().enumerate() {
            let Some((lo, hi)) = dof.range else { continue };
            for (upper, dist) in [(false, q[k] - lo), (true, hi - q[k])] {
                if dist < 0.0 {
                    let mut jac = vec![0.0; nv];
                    jac[k] = if upper { -1.0 } else { 1.0 };
                    let w = inv.dof[k];
                    rows.push(finish(
                        RowKind::Limit { dof: k, upper },
                        jac,
                        dist,
                        0.0,
                        dof.solref_limit,
                        dof.solimp_limit,
                        &|d| ((1.0 - d) / d * w).max(1e-15),
                        0.0,
                    ));
                }
            }
        }
        for (c, cap) in self.capsules.iter().enumerate() {
            if self.contactless.contains(&c) {
                continue;
            }
            let margin = cap.margin + self.floor.margin;
            let mu = cap.friction.max(self.floor.friction);
            let solref = [
                0.5 * (cap.solref[0] + self.floor.solref[0]),
                0.5 * (cap.solref[1] + self.floor.solref[1]),
            ];
            let solimp: [f64; 5] =
                std::array::from_fn(|i| 0.5 * (cap.solimp[i] + self.floor.solimp[i]));
            for (end, r0) in [cap.a, cap.b].into_iter().enumerate() {
                let e = self.point(&kin.theta, &kin.pivot, cap.body, r0);
                let dist = e[1] - cap.radius;
                if dist >= margin {
                    continue;
                }
                let p = [e[0], 0.5 * dist];
                let jp = self.point_jacobian(kin, cap.body, p);
                let (jt, jn): (Vec<f64>, Vec<f64>) = jp.iter().map(|c| (c[0], c[1])).unzip();
                let w = inv.body[cap.body];
                // pyramidal regulariser with impratio 1: R = 2μ² (1 − d)/d · W_b (1 + μ²)
                let r_of = |d: f64| 2.0 * mu * mu * (1.0 - d) / d * w * (1.0 + mu * mu);
                for edge in 0..4 {
                    let jac: Vec<f64> = match edge {
                        0 => jn.iter().zip(&jt).map(|(n, t)| n + mu * t).collect(),
                        1 => jn.iter().zip(&jt).map(|(n, t)| n - mu * t).collect(),
                        _ => jn.clone(), // out-of-plane edges: their tangent Jacobian is 0
                    };
                    rows.push(finish(
                        RowKind::Contact {
                            capsule: c,
                            end,
                            edge,
                        },
                        jac,
                        dist,
                        margin,
                        solref,
                        solimp,
                        &r_of,
                        mu,
                    ));
                }
            }
        }
        rows
    }

    /// Constrained acceleration at (q, v, ctrl): (a, f_smooth, qfrc_constraint = Jᵀ f, rows,
    /// row forces f).
    pub fn constrained_acceleration(
        &self,
        q: &[f64],
        v: &[f64],
        ctrl: &[f64],
        inv: &InverseWeights,
    ) -> Solved {
        let nv = self.nv();
        let kin = self.kinematics(q);
        let mass = self.mass_matrix_at(&kin);
        let m = SpdFactor::new(&mass);
        let f_smooth = self.smooth_force_at(&kin, q, v, ctrl);
        let a0 = m.solve(&f_smooth);
        let rows = self.constraint_rows_at(&kin, q, v, inv);
        let n = rows.len();
        if n == 0 {
            return Solved {
                qacc: a0,
                mass_matrix: mass,
                qfrc_smooth: f_smooth,
                qfrc_constraint: vec![0.0; nv],
                rows,
                forces: Vec::new(),
            };
        }
        let (qacc, forces) = match self.solver {
            Solver::Newton => primal_newton(&mass, &a0, &rows),
            Solver::GaussSeidel => dual_gauss_seidel(&m, &a0, &rows),
        };
        let mut qfrc_constraint = vec![0.0; nv];
        for (r, f) in rows.iter().zip(&forces) {
            for (out, j) in qfrc_constraint.iter_mut().zip(&r.jac) {
                *out += j * f;
            }
        }
        Solved {
            qacc,
            mass_matrix: mass,
            qfrc_smooth: f_smooth,
            qfrc_constraint,
            rows,
            forces,
        }
    }
}

/// The result of one constrained evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct Solved {
    /// Constrained generalised acceleration a = a₀ + M⁻¹Jᵀf (nv values).
    pub qacc: Vec<f64>,
    /// M(q), row-major (the Euler step reuses it for its implicit damping).
    pub mass_matrix: Vec<f64>,
    /// Smooth generalised force f_smooth = τ_passive + τ_act − c (nv values).
    pub qfrc_smooth: Vec<f64>,
    /// Generalised constraint force Jᵀf (nv values; zeros without rows).
    pub qfrc_constraint: Vec<f64>,
    /// The active constraint rows, limits first, then four per contact.
    pub rows: Vec<Row>,
    /// Row forces f ≥ 0, one per row.
    pub forces: Vec<f64>,
}

/// The dual problem min_{f ≥ 0} ½ fᵀ(A + R)f + fᵀ(J a₀ − aref), A = J M⁻¹ Jᵀ, by projected
/// Gauss–Seidel; returns (a₀ + M⁻¹ Jᵀ f, f).
fn dual_gauss_seidel(m: &SpdFactor, a0: &[f64], rows: &[Row]) -> (Vec<f64>, Vec<f64>) {
    let n = rows.len();
    // A = J M⁻¹ Jᵀ through M⁻¹ Jᵀ columns
    let minv_jt = m.solve_many(&rows.iter().map(|r| r.jac.as_slice()).collect::<Vec<_>>());
    let mut a = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = dot(&rows[i].jac, &minv_jt[j]);
        }
        a[i * n + i] += rows[i].r;
    }
    let b: Vec<f64> = rows.iter().map(|r| dot(&r.jac, a0) - r.aref).collect();
    let forces = projected_gauss_seidel(&a, &b, n);
    let mut qacc = a0.to_vec();
    for (column, f) in minv_jt.iter().zip(&forces) {
        for (out, c) in qacc.iter_mut().zip(column) {
            *out += c * f;
        }
    }
    (qacc, forces)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// MuJoCo's primal formulation (§5.4): minimise over the acceleration a
///   c(a) = ½ (a − a₀)ᵀ M (a − a₀) + Σᵢ ½ min(0, rᵢ)² / Rᵢ,   rᵢ = Jᵢ a − arefᵢ,
/// whose minimiser is the dual's a = a₀ + M⁻¹ Jᵀ f with fᵢ = max(0, −rᵢ/Rᵢ). c is convex and
/// piecewise quadratic, so Newton's method with an exact line search ends once the set of
/// active rows (rᵢ < 0) stops changing: each step solves (M + Σ_active JᵢᵀJᵢ/Rᵢ) δ = −∇c.
/// Returns (a, f).
fn primal_newton(mass: &[f64], a0: &[f64], rows: &[Row]) -> (Vec<f64>, Vec<f64>) {
    let (nv, n) = (a0.len(), rows.len());
    let mut a = a0.to_vec();
    let residuals = |a: &[f64], r: &mut Vec<f64>| {
        r.clear();
        r.extend(rows.iter().map(|row| dot(&row.jac, a) - row.aref));
    };
    let mut r = Vec::with_capacity(n);
    residuals(&a, &mut r);
    // buffers reused by every iteration
    let (mut active, mut delta, mut hessian) = (vec![false; n], vec![0.0; nv], vec![0.0; nv * nv]);
    let (mut j_delta, mut m_delta) = (vec![0.0; n], vec![0.0; nv]);
    for _ in 0..100 {
        for (on, &x) in active.iter_mut().zip(&r) {
            *on = x < 0.0;
        }
        // gradient M(a − a₀) + Σ_active Jᵢ rᵢ/Rᵢ and Hessian M + Σ_active JᵢᵀJᵢ/Rᵢ; the step
        // δ = −H⁻¹ ∇c is solved in place in the gradient's buffer
        hessian.copy_from_slice(mass);
        for (i, g) in delta.iter_mut().enumerate() {
            *g = (0..nv).map(|j| mass[i * nv + j] * (a[j] - a0[j])).sum();
        }
        for ((row, &ri), _) in rows.iter().zip(&r).zip(&active).filter(|(_, on)| **on) {
            let w = 1.0 / row.r;
            for i in 0..nv {
                delta[i] += row.jac[i] * ri * w;
                for j in 0..nv {
                    hessian[i * nv + j] += row.jac[i] * row.jac[j] * w;
                }
            }
        }
        SpdFactor::new(&hessian).solve_in_place(&mut delta);
        for d in delta.iter_mut() {
            *d = -*d;
        }
        for (jd, row) in j_delta.iter_mut().zip(rows) {
            *jd = dot(&row.jac, &delta);
        }
        for (i, md) in m_delta.iter_mut().enumerate() {
            *md = dot(&mass[i * nv..(i + 1) * nv], &delta);
        }
        let alpha = exact_line_search(&a, a0, &delta, &m_delta, &r, &j_delta, rows);
        for (ak, dk) in a.iter_mut().zip(&delta) {
            *ak += alpha * dk;
        }
        residuals(&a, &mut r);
        let same_active = r.iter().zip(&active).all(|(&x, &on)| (x < 0.0) == on);
        if same_active && (alpha - 1.0).abs() < 1e-12 {
            // the step was the exact minimiser of the quadratic with this active set
            break;
        }
        let scale = 1.0 + a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if delta.iter().all(|d| d.abs() < 1e-15 * scale) {
            break;
        }
    }
    let forces = r
        .iter()
        .zip(rows)
        .map(|(&x, row)| (-x / row.r).max(0.0))
        .collect();
    (a, forces)
}

/// argmin over α ≥ 0 of c(a + α δ): the root of the increasing piecewise-linear
/// φ'(α) = δᵀM(a − a₀) + α δᵀMδ + Σᵢ (Jᵢδ) min(0, rᵢ + α Jᵢδ)/Rᵢ, by Newton steps on φ'
/// safeguarded by a bracket (exact once the step lands on the root's linear piece).
fn exact_line_search(
    a: &[f64],
    a0: &[f64],
    delta: &[f64],
    m_delta: &[f64],
    r: &[f64],
    j_delta: &[f64],
    rows: &[Row],
) -> f64 {
    let base: f64 = m_delta
        .iter()
        .zip(a.iter().zip(a0))
        .map(|(md, (x, x0))| md * (x - x0))
        .sum();
    let curvature: f64 = dot(m_delta, delta);
    let slope_at = |alpha: f64| -> (f64, f64) {
        let (mut d1, mut d2) = (base + alpha * curvature, curvature);
        for ((ri, jd), row) in r.iter().zip(j_delta).zip(rows) {
            let ra = ri + alpha * jd;
            if ra < 0.0 {
                d1 += jd * ra / row.r;
                d2 += jd * jd / row.r;
            }
        }
        (d1, d2)
    };
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut alpha = 1.0;
    for _ in 0..60 {
        let (d1, d2) = slope_at(alpha);
        if d1.abs() <= 1e-14 * (1.0 + base.abs()) {
            return alpha;
        }
        if d1 < 0.0 {
            lo = alpha;
        } else {
            hi = alpha;
        }
        let newton = alpha - d1 / d2;
        alpha = if newton > lo && newton < hi {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            2.0 * alpha
        };
        if hi - lo < 1e-15 * (1.0 + lo) {
            break;
        }
    }
    alpha
}

/// min_{f ≥ 0} ½ fᵀ H f + fᵀ b by projected Gauss–Seidel sweeps in row order, from f = 0,
/// until the largest change of a sweep is below 1e-12 (1 + max f), at most 1000 sweeps
/// (walkers.md §5.4: cold starts need 20–50 sweeps on Hopper, 200+ on the others).
fn projected_gauss_seidel(h: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut f = vec![0.0; n];
    for _ in 0..1000 {
        let mut change: f64 = 0.0;
        for i in 0..n {
            let residual: f64 = (0..n).map(|j| h[i * n + j] * f[j]).sum::<f64>() + b[i];
            let new = (f[i] - residual / h[i * n + i]).max(0.0);
            change = change.max((new - f[i]).abs());
            f[i] = new;
        }
        let scale = 1.0 + f.iter().copied().fold(0.0, f64::max);
        if change < 1e-12 * scale {
            break;
        }
    }
    f
}
