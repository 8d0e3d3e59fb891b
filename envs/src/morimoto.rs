//! The planar three-link and five-link bipeds of Morimoto, Cheng, Atkeson & Zeglin (ICRA 2004,
//! "A simple reinforcement learning algorithm for biped walking"), on the planar simulator —
//! spec: walkers.md §11.
//!
//! From the paper: planar robots with a short torso, point (round) feet and no ankles, the
//! masses, lengths and inertias below; the learner chooses the **foot placement** at the
//! Poincaré sections (oscillator phase π/2 and 3π/2) from the state there; phase oscillators
//! estimate the walking timing and the walking frequency adapts at every touchdown. The PD
//! gains, the joint trajectories, the ground model, the reset and the reward constants are
//! walkers.md's *choices* (marked so below): the environment is well defined, not numerically
//! the paper's.
//!
//! One environment step runs from one decision to the next (about a quarter to half a
//! second of simulation at h = 0.5 ms). Observation (paper-style) x = (d, ḋ): the horizontal
//! distance from the stance foot to the hip and the hip's horizontal velocity; the extended
//! option adds hip height and rate, trunk pitch and rate, and ω̂. Action: u ∈ [0, 0.6] rad, the
//! swing hip's angle at the coming touchdown (a finite value outside is clipped). Reward at the
//! next section: k_v·v̄ + k_h·(z_hip − h_ref) with v̄ the step's mean hip velocity; a fall gives
//! −1 and terminates; 200 decisions.

use std::f64::consts::PI;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{
    Action, Env, EnvError, EpisodeClock, Space, Step, check_continuous, check_state,
};
use crate::planar::{
    Actuator, Body, Capsule, Dof, Floor, Integrator, InverseWeights, Kinematics, Model, Solver,
};
use crate::render::Figure;

/// Which robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Links {
    /// Trunk and two straight legs.
    Three,
    /// Trunk, two thighs and two shins (knees).
    Five,
}

/// Foot sphere radius r_f (choice).
pub const FOOT_RADIUS: f64 = 0.01;
/// Simulation step (choice): keeps K_p·h²/I_trunk small for the near-massless trunk.
pub const TIMESTEP: f64 = 0.0005;
/// PD servo saturation |τ| ≤ 3 N m (choice).
pub const TORQUE_LIMIT: f64 = 3.0;
const JOINT_DAMPING: f64 = 0.01;
/// (K_p, K_d) of the hips (choice, §11.2).
const HIP_GAINS: (f64, f64) = (5.0, 0.05);
/// The knees' (K_p, K_d). walkers.md suggests (3, 0.03), but the stance knee then buckles:
/// the body above it (3.4 kg) makes a flexed knee collapse with ≈ 3.4 N m/rad, more than
/// K_p = 3 resists (measured: the stance knee reached 0.5 rad within the first half-cycle).
/// Our choice, 20 and 0.2 (K_p·h²/I stays ≈ 3e-3 for the shin).
const KNEE_GAINS: (f64, f64) = (20.0, 0.2);
const LEG_LENGTH: f64 = 0.4;
/// Standing hip height L + r_f.
pub const STANDING_HEIGHT: f64 = LEG_LENGTH + FOOT_RADIUS;
/// Oscillator (choices, §11.3).
const K_OMEGA: f64 = 0.3;
const OMEGA_MIN: f64 = PI / 0.6;
const OMEGA_MAX: f64 = PI / 0.15;
const OMEGA_INITIAL: f64 = PI / 0.3;
/// Foot-placement action range and the placement before the first decision.
pub const ACTION_RANGE: (f64, f64) = (0.0, 0.6);
const INITIAL_PLACEMENT: f64 = 0.3;
/// Reward constants (choice, §11.5).
const K_VELOCITY: f64 = 1.0;
const K_HEIGHT: f64 = 10.0;
/// Five-link knee profile (choice, §11.4).
const KNEE_STRAIGHT: f64 = 0.05;
const KNEE_FLEXED: f64 = 0.7;

/// The robot as data on the planar core (§11.1): floating trunk at the hip, hips with axis
/// sign −1 (positive = leg forward), knees with sign +1 (positive = flexion), link COMs at
/// mid-length, a foot sphere at each leg tip (the only capsules that touch the floor; the
/// others are outlines for drawing), Euler at 0.5 ms. The PD derivative gains are joint
/// dampers, so they sit in the implicit damping (§11.1's stiffness warning).
pub fn biped_model(links: Links) -> Model {
    let h = STANDING_HEIGHT;
    let contact = |name, body, at: [f64; 2]| Capsule {
        name,
        body,
        a: at,
        b: at,
        radius: FOOT_RADIUS,
        friction: 1.0,
        solref: [0.02, 1.0],
        solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
        margin: 0.0,
    };
    let outline = |name, body, a, b| Capsule {
        radius: 0.006,
        b,
        ..contact(name, body, a)
    };
    let hinge = |name, range, gains: (f64, f64)| Dof {
        range: Some(range),
        damping: JOINT_DAMPING + gains.1,
        ..Dof::new(name)
    };
    let body = |name, parent, dof, sign, anchor: [f64; 2], mass, com: [f64; 2], inertia| Body {
        name,
        parent,
        dof,
        sign,
        anchor,
        frame: anchor,
        mass,
        com,
        inertia,
    };
    let mut bodies = vec![body(
        "trunk",
        None,
        2,
        1.0,
        [0.0, h],
        2.0,
        [0.0, h + 0.005],
        1.0e-4,
    )];
    let mut dofs = vec![Dof::new("rootx"), Dof::new("rootz"), Dof::new("rooty")];
    let mut capsules = vec![outline("trunk", 0, [0.0, h], [0.0, h + 0.01])];
    let mut contactless = vec![0];
    let foot = [0.0, FOOT_RADIUS];
    for names in &SIDES {
        let hip_dof = dofs.len();
        match links {
            Links::Three => {
                let leg = bodies.len();
                bodies.push(body(
                    names.leg,
                    Some(0),
                    hip_dof,
                    -1.0,
                    [0.0, h],
                    0.8,
                    [0.0, h - 0.2],
                    1.0e-2,
                ));
                dofs.push(hinge(names.hip, (-1.5, 1.5), HIP_GAINS));
                contactless.push(capsules.len());
                capsules.push(outline(names.leg, leg, [0.0, h], foot));
                capsules.push(contact(names.foot, leg, foot));
            }
            Links::Five => {
                let (thigh, knee_z) = (bodies.len(), h - 0.2);
                bodies.push(body(
                    names.thigh,
                    Some(0),
                    hip_dof,
                    -1.0,
                    [0.0, h],
                    0.64,
                    [0.0, h - 0.1],
                    6.9e-4,
                ));
                bodies.push(body(
                    names.shin,
                    Some(thigh),
                    hip_dof + 1,
                    1.0,
                    [0.0, knee_z],
                    0.15,
                    [0.0, knee_z - 0.1],
                    1.4e-4,
                ));
                dofs.push(hinge(names.hip, (-1.5, 1.5), HIP_GAINS));
                dofs.push(hinge(names.knee, (0.0, 2.0), KNEE_GAINS));
                contactless.extend([capsules.len(), capsules.len() + 1]);
                capsules.push(outline(names.thigh, thigh, [0.0, h], [0.0, knee_z]));
                capsules.push(outline(names.shin, thigh + 1, [0.0, knee_z], foot));
                capsules.push(contact(names.foot, thigh + 1, foot));
            }
        }
    }
    let actuators = (3..dofs.len())
        .map(|dof| Actuator {
            dof,
            gear: 1.0,
            // the servo saturates its own torque; the damping share is added back (see `servo`)
            ctrl_range: (f64::NEG_INFINITY, f64::INFINITY),
        })
        .collect();
    let mut qpos0 = vec![0.0; dofs.len()];
    qpos0[1] = h;
    Model {
        name: match links {
            Links::Three => "morimoto-three-link",
            Links::Five => "morimoto-five-link",
        },
        bodies,
        dofs,
        capsules,
        actuators,
        qpos0,
        timestep: TIMESTEP,
        frame_skip: 1,
        integrator: Integrator::Euler,
        gravity: 9.81,
        gravity_x: 0.0,
        floor: Floor {
            friction: 1.0,
            solref: [0.02, 1.0],
            solimp: [0.9, 0.95, 0.001, 0.5, 2.0],
            margin: 0.0,
        },
        contactless,
        solver: Solver::Newton,
    }
}

/// The part names of one side, as the model lists them.
struct PartNames {
    leg: &'static str,
    hip: &'static str,
    thigh: &'static str,
    shin: &'static str,
    knee: &'static str,
    foot: &'static str,
}

const SIDES: [PartNames; 2] = [
    PartNames {
        leg: "right_leg",
        hip: "right_hip",
        thigh: "right_thigh",
        shin: "right_shin",
        knee: "right_knee",
        foot: "right_foot",
    },
    PartNames {
        leg: "left_leg",
        hip: "left_hip",
        thigh: "left_thigh",
        shin: "left_shin",
        knee: "left_knee",
        foot: "left_foot",
    },
];

/// A quintic on [s0, s1] from (p0, p0', p0'') to (p1, 0, 0), derivatives in s; held at p1
/// beyond s1 and at p(s0) before s0 (minimum-jerk profile, §11.4).
#[derive(Clone, Debug, PartialEq)]
pub struct Quintic {
    /// Start of the profile (in the half-cycle phase s).
    pub s0: f64,
    /// End of the profile; `s1 == s0` for a constant.
    pub s1: f64,
    /// c_0..c_5 of p(s) = Σ c_i (s − s0)^i.
    pub coeffs: [f64; 6],
}

impl Quintic {
    /// The quintic from `start` = (p0, p0', p0'') at `s0` to `end` at rest at `s1`; an interval
    /// shorter than 1e-12 gives the constant `end`.
    pub fn new(s0: f64, start: [f64; 3], s1: f64, end: f64) -> Self {
        let [p0, v0, a0] = start;
        let t = s1 - s0;
        if t <= 1e-12 {
            return Quintic {
                s0,
                s1: s0,
                coeffs: [end, 0.0, 0.0, 0.0, 0.0, 0.0],
            };
        }
        // remaining position, velocity and acceleration to cover with c3 τ³ + c4 τ⁴ + c5 τ⁵
        let a = end - p0 - v0 * t - 0.5 * a0 * t * t;
        let b = -v0 - a0 * t;
        let c = -a0;
        let (t2, t3) = (t * t, t * t * t);
        Quintic {
            s0,
            s1,
            coeffs: [
                p0,
                v0,
                0.5 * a0,
                (10.0 * a - 4.0 * b * t + 0.5 * c * t2) / t3,
                (-15.0 * a + 7.0 * b * t - c * t2) / (t3 * t),
                (6.0 * a - 3.0 * b * t + 0.5 * c * t2) / (t3 * t2),
            ],
        }
    }

    /// A constant.
    pub fn hold(value: f64) -> Self {
        Quintic::new(0.0, [value, 0.0, 0.0], 0.0, value)
    }

    /// (p, dp/ds, d²p/ds²) at s.
    pub fn eval(&self, s: f64) -> [f64; 3] {
        let c = &self.coeffs;
        if s >= self.s1 {
            let t = self.s1 - self.s0;
            let p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
            return [p, 0.0, 0.0];
        }
        let t = (s - self.s0).max(0.0);
        [
            c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5])))),
            c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5]))),
            2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5])),
        ]
    }
}

/// The five-link swing knee's target over the half-cycle: flex 0.05 → 0.7 over s ∈ [0, 0.4],
/// hold, extend back to 0.05 over [0.5, 0.9], hold (§11.4).
fn swing_knee_target(s: f64) -> f64 {
    if s < 0.5 {
        Quintic::new(0.0, [KNEE_STRAIGHT, 0.0, 0.0], 0.4, KNEE_FLEXED).eval(s)[0]
    } else {
        Quintic::new(0.5, [KNEE_FLEXED, 0.0, 0.0], 0.9, KNEE_STRAIGHT).eval(s)[0]
    }
}

/// A leg of the biped; the right leg is the stance leg after reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The right leg (the first chain of the model).
    Right,
    /// The left leg (the second chain).
    Left,
}

impl Side {
    fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }
    fn index(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => 1,
        }
    }
}

/// Where each leg's parts are in the model.
#[derive(Clone, Debug)]
struct Leg {
    hip: usize,
    knee: Option<usize>,
    /// The body carrying the foot and the foot capsule.
    foot_body: usize,
    foot_capsule: usize,
}

/// Why a decision point was reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Decision {
    /// The oscillator crossed the half-cycle's section (φ = π/2 or 3π/2).
    Section,
    /// A touchdown ended a half-cycle before its section, or the episode began.
    Touchdown,
}

/// What one simulation step led to (a fall wins over a decision reached at the same step).
enum SimEvent {
    Running,
    Decision,
    Fell,
}

/// The walking controller's state: oscillator, stance leg, swing plan, scuffing guard.
#[derive(Clone, Debug, PartialEq)]
struct Gait {
    stance: Side,
    /// φ: 0 at right touchdown, π at left touchdown, advancing at ω̂ (not wrapped: the
    /// half-cycle phase saturates at 1 if a touchdown is late).
    phase: f64,
    omega: f64,
    /// Time since reset and of the latest touchdown (s).
    time: f64,
    last_touchdown: f64,
    swing_hip: Quintic,
    placement: f64,
    /// This half-cycle's decision has been taken.
    decided: bool,
    /// The swing foot's floor contact was active at the previous simulation step.
    swing_was_touching: bool,
    /// Three-link: the swing foot's contact is off until it is ahead and above (§11.4).
    swing_contact_off: bool,
}

impl Gait {
    /// Just after a right-foot touchdown: the left leg swings from `swing_hip_angle` towards
    /// the initial placement, ω̂ at its initial value, the trailing foot still on the floor.
    fn after_right_touchdown(swing_hip_angle: f64) -> Self {
        Gait {
            stance: Side::Right,
            phase: 0.0,
            omega: OMEGA_INITIAL,
            time: 0.0,
            last_touchdown: 0.0,
            swing_hip: Quintic::new(0.0, [swing_hip_angle, 0.0, 0.0], 1.0, INITIAL_PLACEMENT),
            placement: INITIAL_PLACEMENT,
            decided: false,
            swing_was_touching: true,
            swing_contact_off: false,
        }
    }

    /// s = (φ − φ_touchdown)/π ∈ [0, 1].
    fn half_cycle(&self) -> f64 {
        let start = match self.stance {
            Side::Right => 0.0,
            Side::Left => PI,
        };
        ((self.phase - start) / PI).clamp(0.0, 1.0)
    }
}

/// Settings of [`MorimotoBiped`]; [`MorimotoConfig::new`] gives the defaults.
#[derive(Clone, Debug)]
pub struct MorimotoConfig {
    /// Three-link or five-link robot.
    pub links: Links,
    /// Add hip height and rate, trunk pitch and rate and ω̂ to (d, ḋ).
    pub extended_observation: bool,
    /// Time limit in decisions (default 200).
    pub max_episode_steps: Option<usize>,
    /// Downhill slope θ (rad) towards +x, by tilting gravity in the planar core (0: level).
    pub slope: f64,
    /// Adapt ω̂ at every touchdown (§11.3); false keeps ω̂ at its initial π/0.3 rad/s (phase
    /// resetting at touchdown stays), the paper's "without adaptation" setting.
    pub adapt: bool,
}

impl MorimotoConfig {
    /// The `links` robot with the paper-style observation (d, ḋ) and 200 decisions.
    pub fn new(links: Links) -> Self {
        MorimotoConfig {
            links,
            extended_observation: false,
            max_episode_steps: Some(200),
            slope: 0.0,
            adapt: true,
        }
    }
}

/// A Morimoto biped as a return-map environment (see the module docs).
pub struct MorimotoBiped {
    cfg: MorimotoConfig,
    model: Model,
    inv: InverseWeights,
    legs: [Leg; 2],
    q: Vec<f64>,
    v: Vec<f64>,
    gait: Gait,
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
    name: &'static str,
}

/// Longest time without a touchdown before it counts as a fall (s).
const MAX_STEP_TIME: f64 = 2.0;
/// Simulation steps one decision may take at most (a safety net: 2 s without a touchdown is
/// a fall long before this).
const MAX_SIM_STEPS: usize = 20_000;

impl MorimotoBiped {
    /// Builds the biped (`MorimotoThreeLink` or `MorimotoFiveLink`); it must be reset before the
    /// first step.
    pub fn new(cfg: MorimotoConfig) -> Self {
        let mut model = biped_model(cfg.links);
        if cfg.slope != 0.0 {
            // a downhill slope: the floor stays z = 0, gravity tilts towards +x
            let g = model.gravity;
            model.gravity = g * cfg.slope.cos();
            model.gravity_x = g * cfg.slope.sin();
        }
        let inv = model.inverse_weights();
        let legs = match cfg.links {
            Links::Three => [
                Leg {
                    hip: 3,
                    knee: None,
                    foot_body: 1,
                    foot_capsule: 2,
                },
                Leg {
                    hip: 4,
                    knee: None,
                    foot_body: 2,
                    foot_capsule: 4,
                },
            ],
            Links::Five => [
                Leg {
                    hip: 3,
                    knee: Some(4),
                    foot_body: 2,
                    foot_capsule: 3,
                },
                Leg {
                    hip: 5,
                    knee: Some(6),
                    foot_body: 4,
                    foot_capsule: 6,
                },
            ],
        };
        let name = match cfg.links {
            Links::Three => "MorimotoThreeLink",
            Links::Five => "MorimotoFiveLink",
        };
        MorimotoBiped {
            q: model.qpos0.clone(),
            v: vec![0.0; model.nv()],
            gait: Gait::after_right_touchdown(0.0),
            model,
            inv,
            legs,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(cfg.max_episode_steps),
            cfg,
            name,
        }
    }

    /// The robot model on the planar core ([`biped_model`]).
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Generalised positions q: hip x, hip z, trunk pitch, then per leg (right, left) the hip
    /// angle and, for the five-link robot, the knee angle (rad).
    pub fn qpos(&self) -> &[f64] {
        &self.q
    }
    /// Generalised velocities q̇, in the order of `qpos`.
    pub fn qvel(&self) -> &[f64] {
        &self.v
    }
    /// The stance leg.
    pub fn stance(&self) -> Side {
        self.gait.stance
    }
    /// The oscillator's frequency estimate ω̂ (rad/s).
    pub fn omega(&self) -> f64 {
        self.gait.omega
    }
    /// The half-cycle phase s ∈ [0, 1] (1/2 at the Poincaré section).
    pub fn half_cycle(&self) -> f64 {
        self.gait.half_cycle()
    }

    /// World position of a leg's foot centre.
    pub fn foot(&self, side: Side) -> [f64; 2] {
        self.foot_at(&self.model.kinematics(&self.q), side)
    }

    /// The foot centre with the poses `kin` of the current q already computed.
    fn foot_at(&self, kin: &Kinematics, side: Side) -> [f64; 2] {
        let leg = &self.legs[side.index()];
        let cap = &self.model.capsules[leg.foot_capsule];
        self.model
            .point(&kin.theta, &kin.pivot, leg.foot_body, cap.a)
    }

    /// (x, z) of the hip, which is the trunk's pitch pivot (q₀, q₁).
    fn hip(&self) -> [f64; 2] {
        [self.q[0], self.q[1]]
    }

    /// The section state: (d, ḋ) and, extended, hip height and rate, pitch and rate, ω̂.
    fn observe(&self) -> Vec<f32> {
        let d = self.hip()[0] - self.foot(self.gait.stance)[0];
        let mut obs = vec![d, self.v[0]];
        if self.cfg.extended_observation {
            obs.extend([self.q[1], self.v[1], self.q[2], self.v[2], self.gait.omega]);
        }
        obs.iter().map(|&x| x as f32).collect()
    }

    /// The servo torques for one simulation step (§11.2, §11.4), as actuator controls:
    /// τ = clamp(K_p (θ_d − θ) − K_d θ̇, ±3); the model's implicit damping applies −K_d θ̇, so
    /// K_d θ̇ is added back — unsaturated this is exactly an implicit PD servo.
    fn servo(&self) -> Vec<f64> {
        let s = self.gait.half_cycle();
        let mut ctrl = vec![0.0; self.model.nu()];
        let mut drive = |dof: usize, target: f64, (kp, kd): (f64, f64)| {
            let (angle, rate) = (self.q[dof], self.v[dof]);
            let torque = (kp * (target - angle) - kd * rate).clamp(-TORQUE_LIMIT, TORQUE_LIMIT);
            // actuator k drives hinge dof 3 + k (see `biped_model`)
            ctrl[dof - 3] = torque + kd * rate;
        };
        let stance = &self.legs[self.gait.stance.index()];
        let swing = &self.legs[self.gait.stance.other().index()];
        // stance hip: the angle it would have with the trunk upright, i.e. q_hip − Θ_trunk
        // (Θ_leg = Θ_trunk − q_hip): its servo torque is −K_p Θ_trunk, which holds the trunk up
        drive(stance.hip, self.q[stance.hip] - self.q[2], HIP_GAINS);
        drive(swing.hip, self.gait.swing_hip.eval(s)[0], HIP_GAINS);
        if let (Some(stance_knee), Some(swing_knee)) = (stance.knee, swing.knee) {
            drive(stance_knee, KNEE_STRAIGHT, KNEE_GAINS);
            drive(swing_knee, swing_knee_target(s), KNEE_GAINS);
        }
        ctrl
    }

    /// A fall (§11.5): hip below 0.6 of standing height, |pitch| > 1 rad, a knee on the floor,
    /// no touchdown for 2 s, or a diverged simulation.
    fn fallen(&self, kin: &Kinematics) -> bool {
        let knee_down = self
            .legs
            .iter()
            .filter_map(|leg| leg.knee.map(|_| kin.pivot[leg.foot_body][1]))
            .any(|z| z < 0.0);
        !self.q.iter().chain(&self.v).all(|x| x.is_finite())
            || self.q[1] < 0.6 * STANDING_HEIGHT
            || self.q[2].abs() > 1.0
            || knee_down
            || self.gait.time - self.gait.last_touchdown > MAX_STEP_TIME
    }

    fn set_swing_contact(&mut self, off: bool) {
        self.gait.swing_contact_off = off;
        let cap = self.legs[self.gait.stance.other().index()].foot_capsule;
        let stance_cap = self.legs[self.gait.stance.index()].foot_capsule;
        self.model
            .contactless
            .retain(|&c| c != cap && c != stance_cap);
        if off {
            self.model.contactless.push(cap);
        }
    }

    /// One simulation step (0.5 ms) of the controller and the robot, outside the decision
    /// loop (for tests and diagnostics); true if a decision point was reached.
    pub fn simulate_one_step(&mut self) -> bool {
        matches!(self.sim_step(), SimEvent::Decision)
    }

    /// One simulation step of the controller and the robot, and what it led to (the poses
    /// are computed once, after the step, for the contact rules and the fall test).
    fn sim_step(&mut self) -> SimEvent {
        let ctrl = self.servo();
        self.model.step(&mut self.q, &mut self.v, &ctrl, &self.inv);
        let kin = self.model.kinematics(&self.q);
        let g = &mut self.gait;
        g.time += TIMESTEP;
        g.phase += g.omega * TIMESTEP;
        let (stance, swing) = (g.stance, g.stance.other());
        let swing_foot = self.foot_at(&kin, swing);
        if self.cfg.links == Links::Three && self.gait.swing_contact_off {
            // the scuffing rule: back on once the swing foot is ahead of the stance foot and
            // clear of the floor; its next contact is the touchdown
            let stance_foot = self.foot_at(&kin, stance);
            if swing_foot[0] > stance_foot[0] && swing_foot[1] - FOOT_RADIUS > 0.0 {
                self.set_swing_contact(false);
            }
        }
        let touching = !self.gait.swing_contact_off && swing_foot[1] - FOOT_RADIUS < 0.0;
        let g = &self.gait;
        let refractory = 0.25 * PI / g.omega;
        let touchdown =
            touching && !g.swing_was_touching && g.time - g.last_touchdown >= refractory;
        self.gait.swing_was_touching = touching;
        let decision = if touchdown {
            self.touchdown()
        } else {
            let g = &self.gait;
            (!g.decided && g.half_cycle() >= 0.5).then_some(Decision::Section)
        };
        if self.fallen(&kin) {
            SimEvent::Fell
        } else if decision.is_some() {
            SimEvent::Decision
        } else {
            SimEvent::Running
        }
    }

    /// The swing foot landed: adapt ω̂, swap the legs, reset the phase, plan the new swing.
    fn touchdown(&mut self) -> Option<Decision> {
        let g = &mut self.gait;
        let step_time = g.time - g.last_touchdown;
        if self.cfg.adapt {
            g.omega = (g.omega + K_OMEGA * (PI / step_time - g.omega)).clamp(OMEGA_MIN, OMEGA_MAX);
        }
        g.last_touchdown = g.time;
        let undecided = !g.decided;
        g.stance = g.stance.other();
        g.phase = match g.stance {
            Side::Right => 0.0,
            Side::Left => PI,
        };
        g.decided = false;
        // the trailing foot is on the floor: it becomes the swing foot
        g.swing_was_touching = true;
        let swing_hip = self.legs[g.stance.other().index()].hip;
        g.swing_hip = Quintic::new(0.0, [self.q[swing_hip], 0.0, 0.0], 1.0, g.placement);
        if self.cfg.links == Links::Three {
            self.set_swing_contact(true);
        }
        // a half-cycle that ended before its section takes its decision here
        undecided.then_some(Decision::Touchdown)
    }

    /// Reset pose (choice): just after a right-foot touchdown — legs split by ±α around the
    /// hip, α = 0.2 + U(±0.02) rad, knees at 0.05, trunk upright, both feet on the floor; the
    /// stance leg rotates about its planted foot so the hip moves forward at
    /// 0.5 + U(±0.05) m/s; the swing leg moves with the hip.
    fn reset_state(&mut self) {
        let alpha = 0.2 + self.rng.random_range(-0.02..0.02);
        let speed = 0.5 + self.rng.random_range(-0.05..0.05);
        let mut q = self.model.qpos0.clone();
        let [right, left] = [&self.legs[0], &self.legs[1]];
        q[right.hip] = alpha;
        q[left.hip] = -alpha;
        for knee in [right.knee, left.knee].into_iter().flatten() {
            q[knee] = KNEE_STRAIGHT;
        }
        self.q = q;
        // lower the hip until the stance foot's sphere rests on the floor
        let lift = self.foot(Side::Right)[1] - FOOT_RADIUS;
        self.q[1] -= lift;
        // pinned stance foot: v_hip = Θ̇ (−r_z, r_x) with r the hip-to-foot vector
        let (hip, foot) = (self.hip(), self.foot(Side::Right));
        let r = [foot[0] - hip[0], foot[1] - hip[1]];
        let leg_rate = speed / -r[1];
        self.v = vec![0.0; self.model.nv()];
        self.v[0] = leg_rate * -r[1];
        self.v[1] = leg_rate * r[0];
        self.v[right.hip] = -leg_rate;
        self.gait = Gait::after_right_touchdown(self.q[left.hip]);
        self.model
            .contactless
            .retain(|&c| c != self.legs[0].foot_capsule && c != self.legs[1].foot_capsule);
        if self.cfg.links == Links::Three {
            self.set_swing_contact(true);
        }
    }
}

impl Env for MorimotoBiped {
    fn name(&self) -> &str {
        self.name
    }
    fn observation_space(&self) -> Space {
        Space::unbounded(if self.cfg.extended_observation { 7 } else { 2 })
    }
    fn action_space(&self) -> Space {
        Space::Box {
            low: vec![ACTION_RANGE.0],
            high: vec![ACTION_RANGE.1],
        }
    }
    fn noop_action(&self) -> Option<Action> {
        Some(Action::F32(vec![INITIAL_PLACEMENT as f32]))
    }
    fn figure(&self) -> Option<Figure> {
        let mut figure = self.model.figure(&self.q);
        figure.seconds_per_step = None;
        Some(figure)
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        self.reset_state();
        self.clock.reset();
        self.observe()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check(self.name)?;
        check_continuous(self.name, action, 1)?;
        let u = action.to_f64()[0].clamp(ACTION_RANGE.0, ACTION_RANGE.1);
        // the new placement: re-plan the swing hip from where its plan is now (§11.4)
        let g = &mut self.gait;
        let s = g.half_cycle();
        g.swing_hip = Quintic::new(s, g.swing_hip.eval(s), 1.0, u);
        g.placement = u;
        if s >= 0.5 {
            g.decided = true;
        }
        let (x0, t0) = (self.q[0], g.time);
        let mut fell = false;
        for _ in 0..MAX_SIM_STEPS {
            match self.sim_step() {
                SimEvent::Running => {}
                SimEvent::Decision => break,
                SimEvent::Fell => {
                    fell = true;
                    break;
                }
            }
        }
        let reward = if fell {
            -1.0
        } else {
            let mean_velocity = (self.q[0] - x0) / (self.gait.time - t0);
            K_VELOCITY * mean_velocity + K_HEIGHT * (self.q[1] - 0.9 * STANDING_HEIGHT)
        };
        let truncated = self.clock.tick(fell);
        Ok(Step {
            obs: self.observe(),
            reward,
            terminated: fell,
            truncated,
        })
    }
    /// q, v, then the controller: φ, ω̂, stance (0 right, 1 left), time, last touchdown,
    /// placement, decided, swing foot touching, swing contact off, the swing plan (s0, s1,
    /// six coefficients).
    fn state(&self) -> Vec<f64> {
        let g = &self.gait;
        let flag = |b: bool| f64::from(u8::from(b));
        let mut s = self.q.clone();
        s.extend(&self.v);
        s.extend([
            g.phase,
            g.omega,
            flag(g.stance == Side::Left),
            g.time,
            g.last_touchdown,
            g.placement,
            flag(g.decided),
            flag(g.swing_was_touching),
            flag(g.swing_contact_off),
            g.swing_hip.s0,
            g.swing_hip.s1,
        ]);
        s.extend(g.swing_hip.coeffs);
        s
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        let nv = self.model.nv();
        check_state(self.name, state, 2 * nv + 17)?;
        let c = &state[2 * nv..];
        let flag = |x: f64| -> Result<bool, EnvError> {
            match x {
                0.0 => Ok(false),
                1.0 => Ok(true),
                _ => Err(EnvError::InvalidState {
                    env: self.name.into(),
                    message: format!("a flag must be 0 or 1, got {x}"),
                }),
            }
        };
        let gait = Gait {
            phase: c[0],
            omega: c[1],
            stance: if flag(c[2])? { Side::Left } else { Side::Right },
            time: c[3],
            last_touchdown: c[4],
            placement: c[5],
            decided: flag(c[6])?,
            swing_was_touching: flag(c[7])?,
            swing_contact_off: flag(c[8])?,
            swing_hip: Quintic {
                s0: c[9],
                s1: c[10],
                coeffs: std::array::from_fn(|k| c[11 + k]),
            },
        };
        self.q = state[..nv].to_vec();
        self.v = state[nv..2 * nv].to_vec();
        self.gait = gait;
        let off = self.gait.swing_contact_off;
        self.set_swing_contact(off);
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.cfg.max_episode_steps
    }
}
