//! A planar robot as data (walkers.md §2): a tree of rigid bodies on hinges under a floating
//! base, capsule geometry, joint parameters and actuators. Every position is in world
//! coordinates (x, z) at the reference pose `qpos0`, where every body frame is aligned with
//! the world, so no body-local frames are needed.

/// One rigid body. The base (body 0) has the dofs x, z (slides) and pitch (dof 2); every other
/// body hangs on one hinge.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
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
    pub mass: f64,
    /// Centre of mass at the reference pose.
    pub com: [f64; 2],
    /// I_yy about the centre of mass.
    pub inertia: f64,
}

/// Per-dof parameters (the three base dofs: all zero, no range).
#[derive(Clone, Debug, PartialEq)]
pub struct Dof {
    pub name: &'static str,
    pub range: Option<(f64, f64)>,
    pub damping: f64,
    pub armature: f64,
    pub stiffness: f64,
    pub springref: f64,
    pub solref_limit: [f64; 2],
    pub solimp_limit: [f64; 5],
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
    pub name: &'static str,
    pub body: usize,
    pub a: [f64; 2],
    pub b: [f64; 2],
    pub radius: f64,
    /// The geom's own sliding friction, solver parameters and margin (contact pairs with the
    /// floor combine them with the floor's, walkers.md §5).
    pub friction: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub margin: f64,
}

/// The floor z = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct Floor {
    pub friction: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub margin: f64,
}

/// A motor: torque = gear · clamp(ctrl, ctrl_range) on one dof.
#[derive(Clone, Debug, PartialEq)]
pub struct Actuator {
    pub dof: usize,
    pub gear: f64,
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

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// MuJoCo's semi-implicit Euler with implicit joint damping.
    Euler,
    /// Classical fourth-order Runge–Kutta.
    Rk4,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    pub name: &'static str,
    pub bodies: Vec<Body>,
    /// One per generalised coordinate: x, z, pitch, then the hinges.
    pub dofs: Vec<Dof>,
    pub capsules: Vec<Capsule>,
    pub actuators: Vec<Actuator>,
    pub qpos0: Vec<f64>,
    pub timestep: f64,
    pub frame_skip: usize,
    pub integrator: Integrator,
    /// g in m/s², acting along −z.
    pub gravity: f64,
    pub floor: Floor,
    /// Capsules that never touch the floor: drawn, not collided (the simple bipeds' leg
    /// outlines; the swing foot while the three-link biped's scuffing rule disables it, §11.4).
    pub contactless: Vec<usize>,
    pub solver: Solver,
}

impl Model {
    /// Number of generalised coordinates (= velocities: the planar tree has no quaternions).
    pub fn nv(&self) -> usize {
        self.dofs.len()
    }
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
