//! The planar simulator's smooth dynamics against MuJoCo (walkers.md §7): at 8 random states
//! per robot, forward kinematics, the mass matrix, bias, passive and actuator forces, the
//! unconstrained acceleration and the energies, all to ≤ 1e-10; plus invariants (M symmetric
//! positive definite and equal to the finite-difference Hessian of the kinetic energy).

mod common;

use common::{ROBOTS, robot, vec_of};
use serde_json::Value;

fn fixtures() -> Value {
    let text = include_str!("data/walkers/random_states.json");
    serde_json::from_str(text).unwrap()
}

/// max |ours − theirs| / max(1, |theirs|) over the elements.
fn check(what: &str, ours: &[f64], theirs: &[f64], tol: f64) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    let worst = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0, f64::max);
    assert!(
        worst <= tol,
        "{what}: deviation {worst:e} > {tol:e}\n ours   {ours:?}\n mujoco {theirs:?}"
    );
}

fn states(name: &str) -> Vec<Value> {
    fixtures()["models"][name]["random_states"]
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn forward_kinematics_matches_mujoco() {
    for name in ROBOTS {
        let m = robot(name);
        for (k, s) in states(name).iter().enumerate() {
            let q = vec_of(&s["qpos"]);
            let kin = m.kinematics(&q);
            let at = |what: &str| format!("{name} state {k} {what}");
            let flat =
                |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().flat_map(vec_of).collect() };
            check(
                &at("body COM"),
                &kin.com.concat(),
                &flat(&s["body_com_xz"]),
                1e-10,
            );
            let frames: Vec<f64> = m
                .bodies
                .iter()
                .enumerate()
                .flat_map(|(b, body)| m.point(&kin.theta, &kin.pivot, b, body.frame))
                .collect();
            check(
                &at("body frames"),
                &frames,
                &flat(&s["body_frame_xz"]),
                1e-10,
            );
            // MuJoCo reports pitch from a quaternion, wrapped to (−π, π]; ours is unwrapped
            let wrapped: Vec<f64> = kin
                .theta
                .iter()
                .zip(vec_of(&s["body_pitch"]))
                .map(|(ours, theirs)| {
                    let turns = ((ours - theirs) / std::f64::consts::TAU).round();
                    ours - turns * std::f64::consts::TAU
                })
                .collect();
            check(
                &at("body pitch"),
                &wrapped,
                &vec_of(&s["body_pitch"]),
                1e-10,
            );
            // hinge anchors (MuJoCo's slide-joint anchors are a convention, not a point of ours)
            let anchors = flat(&s["joint_anchor_xz"]);
            let hinge_anchors: Vec<f64> = kin.pivot.concat();
            check(&at("hinge anchors"), &hinge_anchors, &anchors[4..], 1e-10);
            let caps: Vec<f64> = m
                .capsules
                .iter()
                .flat_map(|c| {
                    let a = m.point(&kin.theta, &kin.pivot, c.body, c.a);
                    let b = m.point(&kin.theta, &kin.pivot, c.body, c.b);
                    [a[0], a[1], b[0], b[1]]
                })
                .collect();
            check(
                &at("capsule ends"),
                &caps,
                &flat(&s["capsule_endpoints_AxAzBxBz"]),
                1e-10,
            );
        }
    }
}

#[test]
fn mass_matrix_bias_passive_actuators_and_energies_match_mujoco() {
    for name in ROBOTS {
        let m = robot(name);
        for (k, s) in states(name).iter().enumerate() {
            let (q, v, u) = (vec_of(&s["qpos"]), vec_of(&s["qvel"]), vec_of(&s["ctrl"]));
            let at = |what: &str| format!("{name} state {k} {what}");
            let mm: Vec<f64> = s["mass_matrix"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(vec_of)
                .collect();
            check(&at("mass matrix"), &m.mass_matrix(&q), &mm, 1e-10);
            check(
                &at("qfrc_bias"),
                &m.bias(&q, &v),
                &vec_of(&s["qfrc_bias"]),
                1e-10,
            );
            check(
                &at("qfrc_passive"),
                &m.passive(&q, &v),
                &vec_of(&s["qfrc_passive"]),
                1e-10,
            );
            check(
                &at("qfrc_actuator"),
                &m.actuator_force(&u),
                &vec_of(&s["qfrc_actuator"]),
                1e-10,
            );
            check(
                &at("qacc (unconstrained)"),
                &m.unconstrained_acceleration(&q, &v, &u),
                &vec_of(&s["qacc_unconstrained"]),
                1e-10,
            );
            let (kinetic, potential) = m.energies(&q, &v);
            check(
                &at("kinetic energy"),
                &[kinetic],
                &[s["kinetic_energy"].as_f64().unwrap()],
                1e-10,
            );
            check(
                &at("potential energy"),
                &[potential],
                &[s["potential_energy"].as_f64().unwrap()],
                1e-10,
            );
        }
    }
}

/// M is symmetric positive definite and equals the Hessian of T(v) = ½ vᵀ M v in v (by
/// central differences of the kinetic energy computed independently from body velocities).
#[test]
fn mass_matrix_is_spd_and_the_hessian_of_kinetic_energy() {
    for name in ROBOTS {
        let m = robot(name);
        let nv = m.nv();
        for s in states(name) {
            let q = vec_of(&s["qpos"]);
            let mm = m.mass_matrix(&q);
            for i in 0..nv {
                for j in 0..nv {
                    assert!((mm[i * nv + j] - mm[j * nv + i]).abs() < 1e-12);
                }
            }
            // kinetic energy from COM velocities and body rates, by finite differences of FK
            let kinetic = |v: &[f64]| -> f64 {
                let h = 1e-6;
                let qp: Vec<f64> = q.iter().zip(v).map(|(q, v)| q + h * v).collect();
                let qm: Vec<f64> = q.iter().zip(v).map(|(q, v)| q - h * v).collect();
                let (kp, km) = (m.kinematics(&qp), m.kinematics(&qm));
                let mut t = 0.0;
                for (b, body) in m.bodies.iter().enumerate() {
                    let vx = (kp.com[b][0] - km.com[b][0]) / (2.0 * h);
                    let vz = (kp.com[b][1] - km.com[b][1]) / (2.0 * h);
                    let w = (kp.theta[b] - km.theta[b]) / (2.0 * h);
                    t += 0.5 * body.mass * (vx * vx + vz * vz) + 0.5 * body.inertia * w * w;
                }
                t + v
                    .iter()
                    .zip(&m.dofs)
                    .map(|(v, d)| 0.5 * d.armature * v * v)
                    .sum::<f64>()
            };
            // T is quadratic in v: M_ij = T(e_i + e_j) − T(e_i) − T(e_j) for i ≠ j, 2T(e_i) on the diagonal
            let e = |i: usize| -> Vec<f64> {
                (0..nv).map(|k| if k == i { 1.0 } else { 0.0 }).collect()
            };
            for i in 0..nv {
                let ti = kinetic(&e(i));
                assert!((2.0 * ti - mm[i * nv + i]).abs() < 1e-6 * mm[i * nv + i].max(1.0));
                for j in (i + 1)..nv {
                    let eij: Vec<f64> = e(i).iter().zip(e(j)).map(|(a, b)| a + b).collect();
                    let mij = kinetic(&eij) - ti - kinetic(&e(j));
                    assert!(
                        (mij - mm[i * nv + j]).abs() < 1e-6 * mm[i * nv + i].max(1.0),
                        "{name} M[{i},{j}] {} vs {mij}",
                        mm[i * nv + j]
                    );
                }
            }
            // positive definite: the Cholesky solve of M x = M·1 returns 1
            let b: Vec<f64> = (0..nv)
                .map(|i| (0..nv).map(|j| mm[i * nv + j]).sum())
                .collect();
            let x = envs::planar::solve_spd(&mm, &b);
            for v in x {
                assert!((v - 1.0).abs() < 1e-9);
            }
        }
    }
}

/// Free flight (no contacts or limits), 200 simulation steps with MuJoCo's Euler (implicit
/// damping) and RK4, control u_j(k) = 0.5 sin(0.1 k (j+1) + j) held per control step:
/// every step's qpos and qvel within 1e-9 of MuJoCo's.
#[test]
fn free_flight_trajectories_match_mujoco_with_euler_and_rk4() {
    use envs::planar::Integrator;
    let data: Value = serde_json::from_str(include_str!("data/walkers/free_flight.json")).unwrap();
    for name in ROBOTS {
        let m = robot(name);
        let ff = &data["models"][name];
        for (key, integrator) in [("euler", Integrator::Euler), ("rk4", Integrator::Rk4)] {
            let (mut q, mut v) = (vec_of(&ff["initial_qpos"]), vec_of(&ff["initial_qvel"]));
            let qs = ff[key]["qpos_after_each_sim_step"].as_array().unwrap();
            let vs = ff[key]["qvel_after_each_sim_step"].as_array().unwrap();
            assert_eq!(qs.len(), 200);
            for step in 0..200 {
                let k = (step / m.frame_skip) as f64;
                let ctrl: Vec<f64> = (0..m.nu())
                    .map(|j| 0.5 * (0.1 * k * (j as f64 + 1.0) + j as f64).sin())
                    .collect();
                m.step_free(&mut q, &mut v, &ctrl, integrator);
                let at = format!("{name} {key} step {step}");
                check(&format!("{at} qpos"), &q, &vec_of(&qs[step]), 1e-9);
                check(&format!("{at} qvel"), &v, &vec_of(&vs[step]), 1e-9);
            }
        }
    }
}

/// Without damping, springs, actuation or contact the energy is conserved (RK4, small step)
/// and the horizontal momentum is constant in free flight.
#[test]
fn energy_and_momentum_are_conserved_in_undamped_free_flight() {
    use envs::planar::Integrator;
    for name in ROBOTS {
        let mut m = robot(name);
        for d in &mut m.dofs {
            d.damping = 0.0;
            d.stiffness = 0.0;
        }
        m.timestep = 1e-4;
        let mut q = m.qpos0.clone();
        q[1] += 3.0;
        let nv = m.nv();
        let mut v: Vec<f64> = (0..nv).map(|k| 0.3 * ((k as f64) * 1.7).sin()).collect();
        let zero = vec![0.0; m.nu()];
        let energy = |q: &[f64], v: &[f64]| {
            let (t, u) = m.energies(q, v);
            t + u
        };
        // horizontal momentum p_x = Σ m_b ċ_b,x = (M v)_0 (row 0 of M is Σ m_b J_cb,x)
        let momentum_x = |q: &[f64], v: &[f64]| {
            let mm = m.mass_matrix(q);
            (0..nv).map(|j| mm[j] * v[j]).sum::<f64>()
        };
        let (e0, p0) = (energy(&q, &v), momentum_x(&q, &v));
        for _ in 0..2_000 {
            m.step_free(&mut q, &mut v, &zero, Integrator::Rk4);
        }
        let (e1, p1) = (energy(&q, &v), momentum_x(&q, &v));
        assert!(
            (e1 - e0).abs() < 1e-8 * e0.abs(),
            "{name}: energy {e0} -> {e1}"
        );
        assert!(
            (p1 - p0).abs() < 1e-9 * p0.abs().max(1.0),
            "{name}: momentum {p0} -> {p1}"
        );
    }
}
