//! Integrators (walkers.md §6), as MuJoCo steps: semi-implicit Euler with implicit joint
//! damping, and classical RK4 with the full evaluation at every stage. This part covers the
//! smooth dynamics (free flight: no contacts or limits); the constraint forces join the
//! evaluation with the contact solver.

use super::dynamics::solve_spd;
use super::model::{Integrator, Model};

impl Model {
    /// One simulation step of length `timestep` without contacts or joint limits, with the
    /// control held constant.
    pub fn step_free(&self, q: &mut [f64], v: &mut [f64], ctrl: &[f64], integrator: Integrator) {
        let h = self.timestep;
        let nv = self.nv();
        match integrator {
            Integrator::Euler => {
                // ã = (M + h·diag(damping))⁻¹ f_smooth: MuJoCo integrates the damping
                // implicitly; then v⁺ = v + h ã, q⁺ = q + h v⁺ (semi-implicit)
                let mut m = self.mass_matrix(q);
                for (k, d) in self.dofs.iter().enumerate() {
                    m[k * nv + k] += h * d.damping;
                }
                let a = solve_spd(&m, &self.smooth_force(q, v, ctrl));
                for k in 0..nv {
                    v[k] += h * a[k];
                    q[k] += h * v[k];
                }
            }
            Integrator::Rk4 => {
                // Butcher tableau c = (0, ½, ½, 1), b = (1/6, 1/3, 1/3, 1/6) on (q, v)
                let accel = |q: &[f64], v: &[f64]| self.unconstrained_acceleration(q, v, ctrl);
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
}
