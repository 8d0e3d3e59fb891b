//! A planar rigid multibody simulator in generalised coordinates (walkers.md): a floating
//! base (x, z, pitch) plus hinges, MuJoCo's sign conventions, robots as data.
//!
//! This first part is the smooth dynamics (§1–4): kinematics, Jacobians, mass matrix, bias,
//! passive and actuator forces, energies. Contacts, joint limits and the integrators follow.

pub mod constraints;
pub mod dynamics;
pub mod integrate;
pub mod model;
pub mod robots;

pub use constraints::{InverseWeights, Row, RowKind, Solved};
pub use dynamics::{Kinematics, SpdFactor, solve_spd};
pub use model::{Actuator, Body, Capsule, Dof, Floor, Integrator, Model, Solver};
