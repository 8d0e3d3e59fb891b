//! Integrators (walkers.md §6), as MuJoCo steps: semi-implicit Euler with implicit joint
//! damping, and classical RK4 with the full evaluation (collision, rows, solve) at every
//! stage. One environment step holds the control for `frame_skip` simulation steps.

use super::constraints::InverseWeights;
use super::dynamics::solve_spd;
use super::model::{Integrator, Model};

impl Model {
    /// (qacc, total generalised force f_smooth + Jᵀf, M(q)) at (q, v); contacts and limits
    /// only with `constraints`.
    fn evaluate(
        &self,
        q: &[f64],
        v: &[f64],
        ctrl: &[f64],
        constraints: Option<&InverseWeights>,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        match constraints {
            None => {
                let kin = self.kinematics(q);
                let f = self.smooth_force_at(&kin, q, v, ctrl);
                let m = self.mass_matrix_at(&kin);
                (solve_spd(&m, &f), f, m)
            }
            Some(inv) => {
                let s = self.constrained_acceleration(q, v, ctrl, inv);
                let total = s
                    .qfrc_smooth
                    .iter()
                    .zip(&s.qfrc_constraint)
                    .map(|(a, b)| a + b)
                    .collect();
                (s.qacc, total, s.mass_matrix)
            }
        }
    }

    /// One simulation step of length `timestep` with `integrator`, the control held constant.
    pub fn step_with(
        &self,
        q: &mut [f64],
        v: &mut [f64],
        ctrl: &[f64],
        integrator: Integrator,
        constraints: Option<&InverseWeights>,
    ) {
        let h = self.timestep;
        let nv = self.nv();
        match integrator {
            Integrator::Euler => {
                // the forces are solved with M; if any joint is damped, MuJoCo then integrates
                // the damping implicitly: ã = (M + h·diag(damping))⁻¹ (f_smooth + Jᵀf).
                // v⁺ = v + h ã, q⁺ = q + h v⁺ (semi-implicit)
                let (qacc, force, mut m) = self.evaluate(q, v, ctrl, constraints);
                let a = if self.dofs.iter().any(|d| d.damping > 0.0) {
                    for (k, d) in self.dofs.iter().enumerate() {
                        m[k * nv + k] += h * d.damping;
                    }
                    solve_spd(&m, &force)
                } else {
                    qacc
                };
                for k in 0..nv {
                    v[k] += h * a[k];
                    q[k] += h * v[k];
                }
            }
            Integrator::Rk4 => {
                // Butcher tableau c = (0, ½, ½, 1), b = (1/6, 1/3, 1/3, 1/6) on (q, v)
                let accel = |q: &[f64], v: &[f64]| self.evaluate(q, v, ctrl, constraints).0;
                let at = |base: &[f64], slope: &[f64], s: f64| -> Vec<f64> {
                    base.iter().zip(slope).map(|(b, d)| b + s * d).collect()
                };
                let (v1, a1) = (v.to_vec(), accel(q, v));
                let (q2, v2) = (at(q, &v1, 0.5 * h), at(v, &a1, 0.5 * h));
                let a2 = accel(&q2, &v2);
                let (q3, v3) = (at(q, &v2, 0.5 * h), at(v, &a2, 0.5 * h));
                let a3 = accel(&q3, &v3);
                let (q4, v4) = (at(q, &v3, h), at(v, &a3, h));
                let a4 = accel(&q4, &v4);
                for k in 0..nv {
                    q[k] += h / 6.0 * (v1[k] + 2.0 * v2[k] + 2.0 * v3[k] + v4[k]);
                    v[k] += h / 6.0 * (a1[k] + 2.0 * a2[k] + 2.0 * a3[k] + a4[k]);
                }
            }
        }
    }

    /// One simulation step without contacts or joint limits (free flight).
    pub fn step_free(&self, q: &mut [f64], v: &mut [f64], ctrl: &[f64], integrator: Integrator) {
        self.step_with(q, v, ctrl, integrator, None)
    }

    /// One simulation step of the full model with its own integrator.
    pub fn step(&self, q: &mut [f64], v: &mut [f64], ctrl: &[f64], inv: &InverseWeights) {
        self.step_with(q, v, ctrl, self.integrator, Some(inv))
    }

    /// One control step: `frame_skip` simulation steps with `ctrl` held.
    pub fn control_step(&self, q: &mut [f64], v: &mut [f64], ctrl: &[f64], inv: &InverseWeights) {
        for _ in 0..self.frame_skip {
            self.step(q, v, ctrl, inv);
        }
    }
}
