//! A planar robot as data (walkers.md §2): a tree of rigid bodies on hinges under a floating
//! base, capsule geometry, joint parameters and actuators. Every position is in world
//! coordinates (x, z) at the reference pose `qpos0`, where every body frame is aligned with
//! the world, so no body-local frames are needed.

/// One rigid body. The base (body 0) has the dofs x, z (slides) and pitch (dof 2); every other
/// body hangs on one hinge.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// MuJoCo's body name, e.g. `torso` (for fixtures and error messages).
    pub name: &'static str,
    /// None for the base; parents come before children.
    pub parent: Option<usize>,
    /// The hinge's dof (2 for the base's pitch).
    pub dof: usize,
    /// Axis sign s: the body's world angle is the parent's plus s · q_dof (MuJoCo axis (0, s, 0)).
    pub sign: f64,
    /// The hinge pivot at the reference pose.
    pub anchor: [f64; 2],
    /// MuJoCo's body frame origin at the reference pose (not always the pivot: Hopper's leg
    /// frame sits at its middle); what MuJoCo reports as the body's position.
    pub frame: [f64; 2],
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass at the reference pose.
    pub com: [f64; 2],
    /// I_yy about the centre of mass.
    pub inertia: f64,
}

/// Per-dof parameters (the three base dofs: all zero, no range).
#[derive(Clone, Debug, PartialEq)]
pub struct Dof {
    /// MuJoCo's joint name, e.g. `rootx` or `thigh_joint`.
    pub name: &'static str,
    /// Joint range (lo, hi) in the dof's unit (rad for hinges); `None` = unlimited.
    pub range: Option<(f64, f64)>,
    /// Viscous damping: τ = −damping·v (implicit in the Euler integrator).
    pub damping: f64,
    /// Rotor inertia added to the mass matrix's diagonal (part of the kinetic energy).
    pub armature: f64,
    /// Joint spring: τ = −stiffness·(q − springref) (only HalfCheetah has springs).
    pub stiffness: f64,
    /// Spring rest position (0 in every model).
    pub springref: f64,
    /// Limit rows' solref (time constant τ_c (s), damping ratio ζ); MuJoCo's default (0.02, 1).
    pub solref_limit: [f64; 2],
    /// Limit rows' solimp (d_0, d_w, width, mid, p), the impedance curve of walkers.md §5.3.
    pub solimp_limit: [f64; 5],
    /// Limit margin; limit rows use 0 (walkers.md §5.2), so this value is kept for MuJoCo
    /// parity and not read.
    pub margin: f64,
}

impl Dof {
    /// A dof with MuJoCo's joint defaults: no range, no damping, armature or spring, and the
    /// default limit solver parameters (solref 0.02 1, solimp 0.9 0.95 0.001 0.5 2). The
    /// three planar base dofs are exactly this; joints override what they set.
    pub fn new(name: &'static str) -> Self {
        Dof {
            name,
            range: None,
            damping: 0.0,
            armature: 0.0,
            stiffness: 0.0,
            springref: 0.0,
            solref_limit: [0.02, 1.0],
            solimp_limit: [0.9, 0.95, 0.001, 0.5, 2.0],
            margin: 0.0,
        }
    }
}

/// A capsule (a segment swept by a sphere) fixed to a body: end points at the reference pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Capsule {
    /// MuJoCo's geom name, e.g. `foot_geom`.
    pub name: &'static str,
    /// Index of the body in [`Model::bodies`] it is fixed to.
    pub body: usize,
    /// First end point, world (x, z) at the reference pose (m).
    pub a: [f64; 2],
    /// Second end point, world (x, z) at the reference pose (m).
    pub b: [f64; 2],
    /// Radius of the swept sphere (m).
    pub radius: f64,
    /// The geom's own sliding friction μ (a contact pair with the floor uses the larger of
    /// the two, walkers.md §5.1).
    pub friction: f64,
    /// Contact solref (time constant τ_c (s), damping ratio ζ), averaged with the floor's.
    pub solref: [f64; 2],
    /// Contact solimp (d_0, d_w, width, mid, p), averaged with the floor's.
    pub solimp: [f64; 5],
    /// Contact margin (m), added to the floor's: a contact is active below the sum.
    pub margin: f64,
}

/// The floor z = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct Floor {
    /// Sliding friction μ; a pair uses the larger of the floor's and the capsule's.
    pub friction: f64,
    /// The floor's solref (τ_c, ζ), averaged with each capsule's.
    pub solref: [f64; 2],
    /// The floor's solimp (d_0, d_w, width, mid, p), averaged with each capsule's.
    pub solimp: [f64; 5],
    /// The floor's margin (m), added to each capsule's.
    pub margin: f64,
}

/// A motor: torque = gear · clamp(ctrl, ctrl_range) on one dof.
#[derive(Clone, Debug, PartialEq)]
pub struct Actuator {
    /// The driven dof (an index into [`Model::dofs`]).
    pub dof: usize,
    /// Torque per unit of control.
    pub gear: f64,
    /// Control range (lo, hi) the control is clamped into before the gear.
    pub ctrl_range: (f64, f64),
}

/// How the constraint forces are solved (walkers.md §5.4); both solve the same convex
/// problem to round-off, the tests check both against MuJoCo's snapshots.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// MuJoCo's primal Newton method with exact line search: a few nv × nv Cholesky solves.
    Newton,
    /// Projected Gauss–Seidel on the dual, from a cold start, to 1e-12.
    GaussSeidel,
}

/// How one simulation step advances (q, v) (walkers.md §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// MuJoCo's semi-implicit Euler with implicit joint damping.
    Euler,
    /// Classical fourth-order Runge–Kutta.
    Rk4,
}

/// A complete planar robot: bodies, dofs, geometry, actuators and simulation options
/// (walkers.md §2); the dynamics are methods in [`dynamics`](super::dynamics),
/// [`constraints`](super::constraints) and [`integrate`](super::integrate).
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// The robot's name, e.g. `hopper`.
    pub name: &'static str,
    /// The bodies, base first, parents before children.
    pub bodies: Vec<Body>,
    /// One per generalised coordinate: x, z, pitch, then the hinges.
    pub dofs: Vec<Dof>,
    /// The collision and drawing geometry.
    pub capsules: Vec<Capsule>,
    /// The motors, in the order of the control vector.
    pub actuators: Vec<Actuator>,
    /// Reference configuration (nv values), where every body frame is aligned with the world.
    pub qpos0: Vec<f64>,
    /// Simulation step h (s).
    pub timestep: f64,
    /// Simulation steps per control step (the control is held over them).
    pub frame_skip: usize,
    /// Semi-implicit Euler or RK4.
    pub integrator: Integrator,
    /// g in m/s², acting along −z.
    pub gravity: f64,
    /// The horizontal component of gravity in m/s², acting along +x: 0 for level ground;
    /// g·sin θ with `gravity` = g·cos θ tilts gravity so the floor is a slope of θ going
    /// down towards +x (the Morimoto bipeds' `slope_deg`).
    pub gravity_x: f64,
    /// The floor's contact parameters.
    pub floor: Floor,
    /// Capsules that never touch the floor: drawn, not collided (the simple bipeds' leg
    /// outlines; the swing foot while the three-link biped's scuffing rule disables it, §11.4).
    pub contactless: Vec<usize>,
    /// Constraint-force solver (every built-in robot uses Newton).
    pub solver: Solver,
}

impl Model {
    /// Number of generalised coordinates (= velocities: the planar tree has no quaternions).
    pub fn nv(&self) -> usize {
        self.dofs.len()
    }
    /// Number of actuators, the length of the control vector.
    pub fn nu(&self) -> usize {
        self.actuators.len()
    }
    /// `b` and its ancestors up to the base: `b` first, the base last (no allocation; the
    /// dynamics walk it in their inner loops).
    pub fn ancestors(&self, b: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::successors(Some(b), move |&k| self.bodies[k].parent)
    }
}

impl Model {
    /// The capsules at configuration `q`, for drawing: the base's as the trunk, the first
    /// chain hanging from the base as the right (or only, or back) leg, the second as the left
    /// (or front) one.
    pub fn figure(&self, q: &[f64]) -> crate::render::Figure {
        use crate::render::{Figure, Limb, Part};
        let kin = self.kinematics(q);
        let base_children: Vec<usize> = (0..self.bodies.len())
            .filter(|&b| self.bodies[b].parent == Some(0))
            .collect();
        let part = |b: usize| {
            // the base's child this body hangs from
            match self
                .ancestors(b)
                .find(|&a| self.bodies[a].parent == Some(0))
            {
                None => Part::Trunk,
                Some(c) if base_children.iter().position(|&x| x == c) == Some(0) => Part::Right,
                Some(_) => Part::Left,
            }
        };
        let limbs = self
            .capsules
            .iter()
            .map(|c| Limb {
                a: self.point(&kin.theta, &kin.pivot, c.body, c.a),
                b: self.point(&kin.theta, &kin.pivot, c.body, c.b),
                radius: c.radius,
                part: part(c.body),
            })
            .collect();
        Figure {
            limbs,
            ground_point: [0.0, 0.0],
            ground_slope: 0.0,
            seconds_per_step: Some(self.timestep * self.frame_skip as f64),
        }
    }
}
