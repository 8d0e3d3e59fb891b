//! Kinematics and smooth dynamics of a planar tree (walkers.md §3–4): forward kinematics,
//! point and angular Jacobians, the mass matrix, the bias force (velocity products and
//! gravity), passive and actuator forces, the unconstrained acceleration and the energies.
//!
//! Conventions (§1): R(θ) = [[cos θ, sin θ], [−sin θ, cos θ]] on (x, z); for a world vector r
//! on a body spinning at ω about +y, dr/dt = ω r⊥ with r⊥ = (r_z, −r_x). The mass matrix and
//! bias use the direct Jacobian sums of §4, which are exact and cheap for nv ≤ 9.

use super::model::Model;

/// r⊥ = (r_z, −r_x).
fn perp(r: [f64; 2]) -> [f64; 2] {
    [r[1], -r[0]]
}
fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
/// R(θ) r.
fn rotate(theta: f64, r: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * r[0] + s * r[1], -s * r[0] + c * r[1]]
}

/// Body poses at one configuration q.
#[derive(Clone, Debug, PartialEq)]
pub struct Kinematics {
    /// World pitch Θ_b of every body.
    pub theta: Vec<f64>,
    /// World position p_b of every body's pivot (the base's: its pitch pivot).
    pub pivot: Vec<[f64; 2]>,
    /// World centre of mass c_b.
    pub com: Vec<[f64; 2]>,
}

/// A 2 × nv point Jacobian, stored as one (∂x, ∂z) pair per column.
pub type PointJacobian = Vec<[f64; 2]>;

impl Model {
    /// Forward kinematics (§3), bodies in tree order.
    pub fn kinematics(&self, q: &[f64]) -> Kinematics {
        let n = self.bodies.len();
        let mut theta = vec![0.0; n];
        let mut pivot = vec![[0.0; 2]; n];
        let mut com = vec![[0.0; 2]; n];
        for (b, body) in self.bodies.iter().enumerate() {
            match body.parent {
                None => {
                    // Θ_0 = s·q_2 (s = +1 for every robot here); p_0 = anchor_0 + (q_0, q_1) − qpos0
                    theta[b] = body.sign * q[body.dof];
                    pivot[b] = [
                        body.anchor[0] + q[0] - self.qpos0[0],
                        body.anchor[1] + q[1] - self.qpos0[1],
                    ];
                }
                Some(p) => {
                    theta[b] = theta[p] + body.sign * q[body.dof];
                    let offset = rotate(theta[p], sub(body.anchor, self.bodies[p].anchor));
                    pivot[b] = [pivot[p][0] + offset[0], pivot[p][1] + offset[1]];
                }
            }
            com[b] = self.point(&theta, &pivot, b, body.com);
        }
        Kinematics { theta, pivot, com }
    }

    /// World position of the point of body `b` that is at `r0` in the reference pose.
    pub fn point(&self, theta: &[f64], pivot: &[[f64; 2]], b: usize, r0: [f64; 2]) -> [f64; 2] {
        let d = rotate(theta[b], sub(r0, self.bodies[b].anchor));
        [pivot[b][0] + d[0], pivot[b][1] + d[1]]
    }

    /// The 2 × nv Jacobian of the world point `r` moving with body `b` (§3): columns 0 and 1
    /// translate, column 2 is (r − p_0)⊥, and each hinge j on the chain adds s_j (r − p_j)⊥.
    pub fn point_jacobian(&self, kin: &Kinematics, b: usize, r: [f64; 2]) -> PointJacobian {
        let mut jac = vec![[0.0; 2]; self.nv()];
        jac[0] = [1.0, 0.0];
        jac[1] = [0.0, 1.0];
        for k in self.ancestors(b) {
            let body = &self.bodies[k];
            let lever = perp(sub(r, kin.pivot[k]));
            jac[body.dof] = [body.sign * lever[0], body.sign * lever[1]];
        }
        jac
    }

    /// The 1 × nv angular Jacobian of body `b`: dΘ_b/dq (constant in the plane).
    pub fn angular_jacobian(&self, b: usize) -> Vec<f64> {
        let mut jac = vec![0.0; self.nv()];
        for k in self.ancestors(b) {
            jac[self.bodies[k].dof] = self.bodies[k].sign;
        }
        jac
    }

    /// M(q) = diag(armature) + Σ_b [m_b J_cbᵀ J_cb + I_b J_Θbᵀ J_Θb], row-major nv × nv.
    pub fn mass_matrix(&self, q: &[f64]) -> Vec<f64> {
        self.mass_matrix_at(&self.kinematics(q))
    }

    /// The non-zero columns of body b's COM Jacobian and angular Jacobian, (dof, J_c, J_Θ):
    /// the two slides, then the hinge of every body on its chain (the base's pitch last).
    /// The other columns are zero, so M and the bias only loop over these (≤ 3 + depth).
    fn chain_columns(
        &self,
        kin: &Kinematics,
        b: usize,
        out: &mut [(usize, [f64; 2], f64); 16],
    ) -> usize {
        out[0] = (0, [1.0, 0.0], 0.0);
        out[1] = (1, [0.0, 1.0], 0.0);
        let mut n = 2;
        for k in self.ancestors(b) {
            let body = &self.bodies[k];
            let lever = perp(sub(kin.com[b], kin.pivot[k]));
            out[n] = (
                body.dof,
                [body.sign * lever[0], body.sign * lever[1]],
                body.sign,
            );
            n += 1;
        }
        n
    }

    /// M at the poses `kin` (see [`Model::mass_matrix`]).
    pub fn mass_matrix_at(&self, kin: &Kinematics) -> Vec<f64> {
        let nv = self.nv();
        let mut m = vec![0.0; nv * nv];
        for (k, dof) in self.dofs.iter().enumerate() {
            m[k * nv + k] += dof.armature;
        }
        let mut cols = [(0, [0.0; 2], 0.0); 16];
        for (b, body) in self.bodies.iter().enumerate() {
            let n = self.chain_columns(kin, b, &mut cols);
            for &(i, ci, ti) in &cols[..n] {
                for &(j, cj, tj) in &cols[..n] {
                    m[i * nv + j] +=
                        body.mass * (ci[0] * cj[0] + ci[1] * cj[1]) + body.inertia * ti * tj;
                }
            }
        }
        m
    }

    /// MuJoCo's qfrc_bias: c(q, v) = Σ_b m_b J_cbᵀ (ā_b + (0, g)), where
    /// ā_b = −Σ_i Ω_{b_i}² (P_{i+1} − P_i) is the velocity-product acceleration of c_b along
    /// its chain b_0 … b_n = b (P_i the chain's pivots, P_{n+1} = c_b, Ω the body rates).
    /// Rotation adds nothing: J_Θ is constant in the plane.
    pub fn bias(&self, q: &[f64], v: &[f64]) -> Vec<f64> {
        self.bias_at(&self.kinematics(q), v)
    }

    /// The bias at the poses `kin` (see [`Model::bias`]).
    pub fn bias_at(&self, kin: &Kinematics, v: &[f64]) -> Vec<f64> {
        let nv = self.nv();
        // body rates Ω_b = Ω_parent + s_b v_dof(b) (parents come first)
        let mut omega = [0.0; 16];
        for (b, body) in self.bodies.iter().enumerate() {
            omega[b] = body.parent.map_or(0.0, |p| omega[p]) + body.sign * v[body.dof];
        }
        let mut c = vec![0.0; nv];
        let mut cols = [(0, [0.0; 2], 0.0); 16];
        for (b, body) in self.bodies.iter().enumerate() {
            // walk up from c_b: the segment of body k runs from its pivot to the next point
            // down the chain (its child's pivot, or c_b for b itself)
            // gravity as the frame's upward acceleration: −g_world = (−g_x, g_z)
            let mut acc = [0.0 - self.gravity_x, self.gravity];
            let mut next = kin.com[b];
            for k in self.ancestors(b) {
                let seg = sub(next, kin.pivot[k]);
                let w2 = omega[k] * omega[k];
                acc[0] -= w2 * seg[0];
                acc[1] -= w2 * seg[1];
                next = kin.pivot[k];
            }
            let n = self.chain_columns(kin, b, &mut cols);
            for &(dof, col, _) in &cols[..n] {
                c[dof] += body.mass * (col[0] * acc[0] + col[1] * acc[1]);
            }
        }
        c
    }

    /// τ_passive = −damping · v − stiffness · (q − springref), per dof.
    pub fn passive(&self, q: &[f64], v: &[f64]) -> Vec<f64> {
        self.dofs
            .iter()
            .enumerate()
            .map(|(k, d)| -d.damping * v[k] - d.stiffness * (q[k] - d.springref))
            .collect()
    }

    /// τ_act: gear · clamp(ctrl, ctrl_range) on each actuator's dof (MuJoCo's ctrllimited).
    pub fn actuator_force(&self, ctrl: &[f64]) -> Vec<f64> {
        let mut tau = vec![0.0; self.nv()];
        for (a, &u) in self.actuators.iter().zip(ctrl) {
            tau[a.dof] += a.gear * u.clamp(a.ctrl_range.0, a.ctrl_range.1);
        }
        tau
    }

    /// Kinetic energy ½ vᵀ M v (armature included) and potential Σ m_b (g c_b,z − g_x c_b,x) +
    /// ½ Σ k (q − q_ref)².
    pub fn energies(&self, q: &[f64], v: &[f64]) -> (f64, f64) {
        let nv = self.nv();
        let m = self.mass_matrix(q);
        let mut kinetic = 0.0;
        for i in 0..nv {
            for j in 0..nv {
                kinetic += 0.5 * v[i] * m[i * nv + j] * v[j];
            }
        }
        let kin = self.kinematics(q);
        let gravity: f64 = self
            .bodies
            .iter()
            .zip(&kin.com)
            .map(|(b, c)| b.mass * (self.gravity * c[1] - self.gravity_x * c[0]))
            .sum();
        let springs: f64 = self
            .dofs
            .iter()
            .zip(q)
            .map(|(d, q)| 0.5 * d.stiffness * (q - d.springref).powi(2))
            .sum();
        (kinetic, gravity + springs)
    }

    /// f_smooth = τ_passive + τ_act − c.
    pub fn smooth_force(&self, q: &[f64], v: &[f64], ctrl: &[f64]) -> Vec<f64> {
        self.smooth_force_at(&self.kinematics(q), q, v, ctrl)
    }

    /// f_smooth with the poses `kin` of q already computed.
    pub fn smooth_force_at(
        &self,
        kin: &Kinematics,
        q: &[f64],
        v: &[f64],
        ctrl: &[f64],
    ) -> Vec<f64> {
        let passive = self.passive(q, v);
        let act = self.actuator_force(ctrl);
        let bias = self.bias_at(kin, v);
        (0..self.nv())
            .map(|k| passive[k] + act[k] - bias[k])
            .collect()
    }

    /// The unconstrained acceleration a_0 = M⁻¹ f_smooth (Cholesky of M).
    pub fn unconstrained_acceleration(&self, q: &[f64], v: &[f64], ctrl: &[f64]) -> Vec<f64> {
        let m = self.mass_matrix(q);
        solve_spd(&m, &self.smooth_force(q, v, ctrl))
    }
}

/// The Cholesky factor of a symmetric positive definite matrix (faer's LLᵀ, factored in
/// place without allocating beyond the factor itself: these are 6 × 6 to 9 × 9 matrices
/// factored tens of times per environment step), reused for any number of right-hand sides.
pub struct SpdFactor {
    n: usize,
    /// Column-major; the lower triangle holds L.
    factor: Vec<f64>,
}

/// Runs `f` with a scratch stack of at least `req` bytes, on the call stack when it fits.
fn with_scratch<R>(
    req: faer::dyn_stack::StackReq,
    f: impl FnOnce(&mut faer::dyn_stack::MemStack) -> R,
) -> R {
    use std::mem::MaybeUninit;
    let mut buffer = [MaybeUninit::<u8>::uninit(); 2048];
    if req.size_bytes() + req.align_bytes() <= buffer.len() {
        f(faer::dyn_stack::MemStack::new(&mut buffer))
    } else {
        let mut heap = faer::dyn_stack::MemBuffer::new(req);
        f(faer::dyn_stack::MemStack::new(&mut heap))
    }
}

impl SpdFactor {
    /// Factors the symmetric n × n matrix `a` (row- or column-major: the same for a symmetric
    /// matrix).
    pub fn new(a: &[f64]) -> Self {
        use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
        let n = (a.len() as f64).sqrt() as usize;
        assert_eq!(n * n, a.len(), "SpdFactor: not a square matrix");
        let mut factor = a.to_vec();
        let req = cholesky_in_place_scratch::<f64>(n, faer::Par::Seq, Default::default());
        with_scratch(req, |stack| {
            let mat = faer::MatMut::from_column_major_slice_mut(&mut factor, n, n);
            cholesky_in_place(
                mat,
                Default::default(),
                faer::Par::Seq,
                stack,
                Default::default(),
            )
            .expect("the matrix is positive definite")
        });
        SpdFactor { n, factor }
    }
    /// b ← A⁻¹ b.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        use faer::linalg::cholesky::llt::solve::solve_in_place;
        let l = faer::MatRef::from_column_major_slice(&self.factor, self.n, self.n);
        let rhs = faer::MatMut::from_column_major_slice_mut(b, self.n, 1);
        with_scratch(faer::dyn_stack::StackReq::EMPTY, |stack| {
            solve_in_place(l, rhs, faer::Par::Seq, stack)
        });
    }
    /// A⁻¹ b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = b.to_vec();
        self.solve_in_place(&mut x);
        x
    }
    /// A⁻¹ b for every b of `rhs`.
    pub fn solve_many(&self, rhs: &[&[f64]]) -> Vec<Vec<f64>> {
        rhs.iter().map(|b| self.solve(b)).collect()
    }
}

/// x = A⁻¹ b for a symmetric positive definite row-major A, through faer's Cholesky.
pub fn solve_spd(a: &[f64], b: &[f64]) -> Vec<f64> {
    SpdFactor::new(a).solve(b)
}
