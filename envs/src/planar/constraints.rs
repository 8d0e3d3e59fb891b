//! Contacts and joint limits (walkers.md §5): MuJoCo's soft constraints reduced to the plane.
//!
//! Collision: each capsule end sphere against the floor, a contact when dist = E_z − r is below
//! the pair margin (capsule margin + floor margin), at p = (E_x, dist/2), normal +z.
//! Rows, in this order: joint limits (J = ±e_k), then four rows per contact (the pyramidal
//! cone with condim 3: J_n ± μ J_t and the two out-of-plane edges, J_n twice).
//! Row parameters (§5.3): impedance d from solimp, K = 1/(d_w² τ_c² ζ²), B = 2/(d_w τ_c),
//! aref = −B J v − K d (pos − margin), regulariser R from the constant inverse weights.
//! The forces solve min_{f ≥ 0} ½ fᵀ(A + R)f + fᵀ(J a_0 − aref), A = J M⁻¹ Jᵀ (§5.4), by
//! projected Gauss–Seidel; then a = a_0 + M⁻¹ Jᵀ f.

use super::dynamics::{Kinematics, SpdFactor};
use super::model::Model;

/// What a constraint row constrains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RowKind {
    /// A joint limit on `dof`, its upper side if `upper`.
    Limit { dof: usize, upper: bool },
    /// Edge `edge` (0..4) of the pyramid of the contact of `capsule`'s end `end` (0 = a, 1 = b).
    Contact {
        capsule: usize,
        end: usize,
        edge: usize,
    },
}

/// One constraint row with MuJoCo's parameters (efc_* in its data).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub kind: RowKind,
    /// 1 × nv Jacobian.
    pub jac: Vec<f64>,
    pub pos: f64,
    pub margin: f64,
    /// Impedance d.
    pub imp: f64,
    pub k: f64,
    pub b: f64,
    /// J v.
    pub vel: f64,
    pub aref: f64,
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
        let kin: Kinematics = self.kinematics(q);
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
                let jp = self.point_jacobian(&kin, cap.body, p);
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
        let m = SpdFactor::new(&self.mass_matrix(q));
        let f_smooth = self.smooth_force(q, v, ctrl);
        let a0 = m.solve(&f_smooth);
        let rows = self.constraint_rows(q, v, inv);
        let n = rows.len();
        if n == 0 {
            return Solved {
                qacc: a0,
                qfrc_smooth: f_smooth,
                qfrc_constraint: vec![0.0; nv],
                rows,
                forces: Vec::new(),
            };
        }
        // A = J M⁻¹ Jᵀ through M⁻¹ Jᵀ columns
        let minv_jt = m.solve_many(&rows.iter().map(|r| r.jac.as_slice()).collect::<Vec<_>>());
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = rows[i]
                    .jac
                    .iter()
                    .zip(&minv_jt[j])
                    .map(|(x, y)| x * y)
                    .sum();
            }
            a[i * n + i] += rows[i].r;
        }
        let b: Vec<f64> = rows
            .iter()
            .map(|r| r.jac.iter().zip(&a0).map(|(j, a)| j * a).sum::<f64>() - r.aref)
            .collect();
        let forces = projected_gauss_seidel(&a, &b, n);
        let mut qacc = a0;
        let mut qfrc_constraint = vec![0.0; nv];
        for (i, r) in rows.iter().enumerate() {
            for k in 0..nv {
                qacc[k] += minv_jt[i][k] * forces[i];
                qfrc_constraint[k] += r.jac[k] * forces[i];
            }
        }
        Solved {
            qacc,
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
    pub qacc: Vec<f64>,
    pub qfrc_smooth: Vec<f64>,
    pub qfrc_constraint: Vec<f64>,
    pub rows: Vec<Row>,
    pub forces: Vec<f64>,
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
