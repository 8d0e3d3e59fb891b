//! The compass-gait walker (walkers.md §12) against the reference gaits generated with sympy
//! and 1e-12 integration tolerances (data/walkers/compass_gait_fixed_points.json), and against
//! physics computed independently here from the point masses.

mod common;

use common::vec_of;
use envs::compass_gait::{
    self, CompassGaitParams, GaitState, find_fixed_point, passive_gait, walking_step,
};
use envs::{Action, CompassGait, CompassGaitConfig, CompassGaitReturnMap, Env, ReturnMapConfig};
use serde_json::Value;

fn reference() -> Value {
    serde_json::from_str(include_str!("data/walkers/compass_gait_fixed_points.json")).unwrap()
}

fn state4(v: &Value) -> GaitState {
    vec_of(v).try_into().unwrap()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn parameters_match_the_reference() {
    let p = &reference()["params"];
    let ours = CompassGaitParams::default();
    assert_eq!(ours.leg_mass, p["m"].as_f64().unwrap());
    assert_eq!(ours.hip_mass, p["m_H"].as_f64().unwrap());
    assert_eq!(ours.a, p["a"].as_f64().unwrap());
    assert_eq!(ours.b, p["b"].as_f64().unwrap());
    assert_eq!(ours.gravity, p["g"].as_f64().unwrap());
    assert_eq!(ours.leg_inertia, p["I"].as_f64().unwrap());
}

/// §12.2: one step from each stored post-impact state returns to it within 1e-6, through the
/// stored pre-impact state, with the stored period and step length.
#[test]
fn one_step_returns_to_each_reference_gait() {
    let params = CompassGaitParams::default();
    for gait in reference()["gaits"].as_array().unwrap() {
        let slope = gait["slope_deg"].as_f64().unwrap().to_radians();
        let post = state4(&gait["post_impact_state"]);
        let step = walking_step(&params, slope, &post, 0.0).unwrap();
        let (dpost, dpre) = (
            max_diff(&step.post_impact, &post),
            max_diff(&step.pre_impact, &state4(&gait["pre_impact_state"])),
        );
        let dperiod = (step.period - gait["step_period_s"].as_f64().unwrap()).abs();
        let dlength = (step.step_length - gait["step_length_m"].as_f64().unwrap()).abs();
        println!(
            "{slope:.4}: post {dpost:.1e} pre {dpre:.1e} period {dperiod:.1e} length {dlength:.1e}"
        );
        assert!(dpost < 1e-6 && dpre < 1e-6 && dperiod < 1e-6 && dlength < 1e-6);
    }
}

/// Our own Newton, started from a passive walk (not from the reference state), finds each
/// gait, and the eigenvalues of our map's Jacobian match the reference's within 1e-6.
#[test]
fn newton_finds_each_gait_with_its_eigenvalues() {
    let params = CompassGaitParams::default();
    for gait in reference()["gaits"].as_array().unwrap() {
        let slope = gait["slope_deg"].as_f64().unwrap().to_radians();
        let fixed = passive_gait(&params, slope).unwrap();
        let dstate = max_diff(&fixed.step.post_impact, &state4(&gait["post_impact_state"]));
        let dperiod = (fixed.step.period - gait["step_period_s"].as_f64().unwrap()).abs();
        let mut worst_eig: f64 = 0.0;
        for reference_eig in gait["poincare_jacobian_eigenvalues"].as_array().unwrap() {
            let (re, im) = (
                reference_eig[0].as_f64().unwrap(),
                reference_eig[1].as_f64().unwrap(),
            );
            let nearest = fixed
                .eigenvalues
                .iter()
                .map(|(r, i)| (r - re).hypot(i - im))
                .fold(f64::INFINITY, f64::min);
            worst_eig = worst_eig.max(nearest);
        }
        let dmax =
            (fixed.max_abs_eigenvalue() - gait["max_abs_eigenvalue"].as_f64().unwrap()).abs();
        println!(
            "{slope:.4}: state {dstate:.1e} period {dperiod:.1e} eigenvalues {worst_eig:.1e} max|λ| {dmax:.1e}"
        );
        assert!(dstate < 1e-6 && dperiod < 1e-6 && worst_eig < 1e-6 && dmax < 1e-6);
        assert!(
            fixed.max_abs_eigenvalue() < 1.0,
            "the passive gait is stable"
        );
    }
}

/// §12.2: at 3° there is also an unstable period-one gait (|λ| ≈ 4.29); Newton started near
/// it lands on it, and the passive walk from there drifts away.
#[test]
fn the_unstable_gait_at_three_degrees() {
    let params = CompassGaitParams::default();
    let slope = 3f64.to_radians();
    let near = [-0.2047, 0.3094, 1.2106, 0.7125];
    let fixed = find_fixed_point(&params, slope, &near, 0.0).unwrap();
    let stated = [-0.204676, 0.309395, 1.210572, 0.712489];
    assert!(
        max_diff(&fixed.step.post_impact, &stated) < 1e-6,
        "{:?}",
        fixed.step.post_impact
    );
    assert!(
        (fixed.max_abs_eigenvalue() - 4.29).abs() < 0.005,
        "{}",
        fixed.max_abs_eigenvalue()
    );
}

/// On the cycle the kinetic energy lost at heel strike equals the potential energy gained by
/// descending one step: (2m + m_H)·g·l·(sin θ_st⁻ − sin θ_sw⁻)·tan γ (5.4981 J at 3°).
#[test]
fn impact_loss_equals_the_height_drop_on_the_cycle() {
    let params = CompassGaitParams::default();
    for gait in reference()["gaits"].as_array().unwrap() {
        let slope = gait["slope_deg"].as_f64().unwrap().to_radians();
        let pre = state4(&gait["pre_impact_state"]);
        let loss = params.kinetic_energy(&pre) - params.kinetic_energy(&params.impact(&pre));
        let total_mass = 2.0 * params.leg_mass + params.hip_mass;
        let drop = params.leg_length() * (pre[0].sin() - pre[1].sin()) * slope.tan();
        let expected = total_mass * params.gravity * drop;
        assert!(
            (loss - expected).abs() < 1e-9,
            "{slope}: {loss} vs {expected}"
        );
        if gait["slope_deg"].as_f64().unwrap() == 3.0 {
            assert!((loss - 5.4981).abs() < 5e-5, "{loss}");
        }
    }
}

/// The point masses of the walker, from the stance foot: (mass, position, velocity).
fn point_masses(p: &CompassGaitParams, s: &GaitState) -> [(f64, [f64; 2], [f64; 2]); 3] {
    let [th_st, th_sw, w_st, w_sw] = *s;
    let l = p.leg_length();
    let unit = |th: f64| [th.sin(), th.cos()];
    let rate = |th: f64, w: f64| [w * th.cos(), -w * th.sin()];
    let (e_st, e_sw) = (unit(th_st), unit(th_sw));
    let (de_st, de_sw) = (rate(th_st, w_st), rate(th_sw, w_sw));
    let hip = [l * e_st[0], l * e_st[1]];
    let hip_v = [l * de_st[0], l * de_st[1]];
    [
        (
            p.leg_mass,
            [p.a * e_st[0], p.a * e_st[1]],
            [p.a * de_st[0], p.a * de_st[1]],
        ),
        (p.hip_mass, hip, hip_v),
        (
            p.leg_mass,
            [hip[0] - p.b * e_sw[0], hip[1] - p.b * e_sw[1]],
            [hip_v[0] - p.b * de_sw[0], hip_v[1] - p.b * de_sw[1]],
        ),
    ]
}

/// Lagrangian from the point masses (stance foot at the origin, z up in the world frame).
fn lagrangian(p: &CompassGaitParams, s: &GaitState) -> f64 {
    let kinetic: f64 = point_masses(p, s)
        .iter()
        .map(|(m, _, v)| 0.5 * m * (v[0] * v[0] + v[1] * v[1]))
        .sum::<f64>()
        + 0.5 * p.leg_inertia * (s[2] * s[2] + s[3] * s[3]);
    let potential: f64 = point_masses(p, s)
        .iter()
        .map(|(m, x, _)| m * p.gravity * x[1])
        .sum();
    kinetic - potential
}

fn with_inertia() -> CompassGaitParams {
    CompassGaitParams {
        leg_inertia: 0.07,
        b: 0.4,
        ..CompassGaitParams::default()
    }
}

const STATES: [GaitState; 3] = [
    [-0.2, 0.3, 1.1, 0.4],
    [0.15, -0.25, 0.9, -1.3],
    [0.4, 0.1, -0.5, 2.0],
];

/// The swing equations satisfy Euler–Lagrange for the point-mass Lagrangian, with the hip
/// torque's generalised force (−u, u): d/dt ∂L/∂q̇ − ∂L/∂q = Q, by finite differences.
#[test]
fn swing_equations_satisfy_euler_lagrange() {
    for params in [CompassGaitParams::default(), with_inertia()] {
        for s in STATES {
            let u = 0.7;
            let acc = params.swing_acceleration(&s, u);
            let partial = |s: &GaitState, i: usize, eps: f64| {
                let (mut plus, mut minus) = (*s, *s);
                plus[i] += eps;
                minus[i] -= eps;
                (lagrangian(&params, &plus) - lagrangian(&params, &minus)) / (2.0 * eps)
            };
            // d/dt of ∂L/∂q̇_i along (q̇, q̈), by a central difference in time
            let h = 1e-4;
            let advance = |dt: f64| -> GaitState {
                [
                    s[0] + dt * s[2],
                    s[1] + dt * s[3],
                    s[2] + dt * acc[0],
                    s[3] + dt * acc[1],
                ]
            };
            for (i, generalised_force) in [-u, u].into_iter().enumerate() {
                let momentum_rate = (partial(&advance(h), 2 + i, 1e-5)
                    - partial(&advance(-h), 2 + i, 1e-5))
                    / (2.0 * h);
                let residual = momentum_rate - partial(&s, i, 1e-6) - generalised_force;
                assert!(
                    residual.abs() < 1e-5,
                    "{params:?} {s:?} coordinate {i}: residual {residual}"
                );
            }
            // and the kinetic energy from M(q) is the point masses'
            let kinetic = lagrangian(&params, &s)
                + point_masses(&params, &s)
                    .iter()
                    .map(|(m, x, _)| m * params.gravity * x[1])
                    .sum::<f64>();
            assert!((params.kinetic_energy(&s) - kinetic).abs() < 1e-12);
        }
    }
}

/// Without torque the swing phase conserves energy (RK4 at 1 ms: drift ≤ 1e-9 over 0.5 s).
#[test]
fn swing_conserves_energy() {
    for params in [CompassGaitParams::default(), with_inertia()] {
        let mut s = STATES[0];
        let energy = |s: &GaitState| params.kinetic_energy(s) + params.potential_energy(s);
        let e0 = energy(&s);
        for _ in 0..500 {
            s = params.rk4(&s, 0.0, 1e-3);
        }
        assert!((energy(&s) - e0).abs() < 1e-9, "{} vs {e0}", energy(&s));
    }
}

fn cross(r: [f64; 2], v: [f64; 2]) -> f64 {
    r[0] * v[1] - r[1] * v[0]
}

/// The impact conserves the walker's angular momentum about the new stance foot and the
/// trailing leg's about the hip, computed here from the point masses (also with leg inertia,
/// which the reference does not cover).
#[test]
fn impact_conserves_the_two_angular_momenta() {
    for params in [CompassGaitParams::default(), with_inertia()] {
        let pre: GaitState = [0.3, -0.22, 1.5, 1.8];
        let post = params.impact(&pre);
        assert_eq!([post[0], post[1]], [pre[1], pre[0]], "the legs swap");
        // cross(r, v) = x·v_z − z·v_x: a leg turning at +ω about its foot has −a²·ω, so a
        // leg's own spin contributes −I·ω in the same convention
        let spin = |w: f64| -params.leg_inertia * w;
        // before: stance foot at the origin, the new pivot is the swing foot
        let pivot = {
            let [dx, dz] = params.foot_to_foot(&pre);
            [dx, dz]
        };
        let before = point_masses(&params, &pre);
        let whole_before: f64 = before
            .iter()
            .map(|(m, x, v)| m * cross([x[0] - pivot[0], x[1] - pivot[1]], *v))
            .sum::<f64>()
            + spin(pre[2])
            + spin(pre[3]);
        let hip_before = before[1].1;
        let trailing_before = before[0].0
            * cross(
                [
                    before[0].1[0] - hip_before[0],
                    before[0].1[1] - hip_before[1],
                ],
                before[0].2,
            )
            + spin(pre[2]);
        // after: the new stance foot is the origin; masses listed stance leg, hip, swing leg
        let after = point_masses(&params, &post);
        let whole_after: f64 = after.iter().map(|(m, x, v)| m * cross(*x, *v)).sum::<f64>()
            + spin(post[2])
            + spin(post[3]);
        let hip_after = after[1].1;
        let trailing_after = after[2].0
            * cross(
                [after[2].1[0] - hip_after[0], after[2].1[1] - hip_after[1]],
                after[2].2,
            )
            + spin(post[3]);
        assert!(
            (whole_before - whole_after).abs() < 1e-12,
            "{whole_before} vs {whole_after}"
        );
        assert!(
            (trailing_before - trailing_after).abs() < 1e-12,
            "{trailing_before} vs {trailing_after}"
        );
        // positions are continuous: the hip seen from the new stance foot is where it was
        let hip_seen_from_pivot = [hip_before[0] - pivot[0], hip_before[1] - pivot[1]];
        assert!(max_diff(&hip_seen_from_pivot, &hip_after) < 1e-12);
    }
}

/// The reference gait is the passive walker's attractor: the continuous-torque env with zero
/// torque walks the whole episode from a noisy reset, heel strike after heel strike, and its
/// Poincaré sections converge to the gait; progress matches the gait's speed. (About 15% of
/// the resets' noise lies outside the basin and the walker falls — that is why the env needs
/// control; `delayrl rollout --env compass-gait --policy zero --episodes 100` shows it. Seed 7
/// is one that walks.)
#[test]
fn continuous_env_walks_passively() {
    let reference = reference();
    let gait = reference["gaits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["slope_deg"].as_f64() == Some(3.0))
        .unwrap();
    let mut env = CompassGait::new(CompassGaitConfig::default()).unwrap();
    env.reset(Some(7));
    let (mut total, mut steps) = (0.0, 0);
    loop {
        let step = env.step(&Action::F32(vec![0.0])).unwrap();
        total += step.reward;
        steps += 1;
        assert!(!step.terminated, "the passive walker fell at step {steps}");
        if step.truncated {
            break;
        }
    }
    assert_eq!(steps, 1000);
    let period = gait["step_period_s"].as_f64().unwrap();
    let expected_strikes = 10.0 / period;
    assert!(
        (env.heel_strikes() as f64 - expected_strikes).abs() <= 1.5,
        "{} strikes",
        env.heel_strikes()
    );
    let section = env.last_section().unwrap();
    let target = compass_gait::section(&state4(&gait["post_impact_state"]));
    assert!(
        max_diff(&section, &target) < 1e-4,
        "{section:?} vs {target:?}"
    );
    let speed = gait["speed_m_per_s"].as_f64().unwrap();
    assert!(
        (total - 10.0 * speed).abs() < 0.05 * 10.0 * speed,
        "progress {total} m in 10 s"
    );
}

#[test]
fn continuous_env_rules() {
    let mut env = CompassGait::new(CompassGaitConfig::default()).unwrap();
    // clipping is the documented rule: 100 N m acts as 5 N m
    let run = |env: &mut CompassGait, u: f32| {
        env.reset(Some(3));
        (0..30)
            .map(|_| env.step(&Action::F32(vec![u])).unwrap().obs)
            .last()
            .unwrap()
    };
    assert_eq!(run(&mut env, 100.0), run(&mut env, 5.0));
    assert_ne!(run(&mut env, 1.0), run(&mut env, 0.0));
    env.reset(Some(3));
    let before = env.state();
    assert!(env.step(&Action::F32(vec![f32::NAN])).is_err());
    assert!(env.step(&Action::F32(vec![0.0, 0.0])).is_err());
    assert_eq!(
        env.state(),
        before,
        "a rejected action leaves the env unchanged"
    );
    // a strong constant torque makes it fall, with reward −1
    env.reset(Some(3));
    let mut last = None;
    for _ in 0..1000 {
        let step = env.step(&Action::F32(vec![-5.0])).unwrap();
        if step.terminated || step.truncated {
            last = Some(step);
            break;
        }
    }
    let last = last.unwrap();
    assert!(last.terminated && last.reward == -1.0, "{last:?}");
    // set_state then a step equals the original continuation
    env.reset(Some(11));
    for _ in 0..37 {
        env.step(&Action::F32(vec![0.3])).unwrap();
    }
    let snapshot = env.state();
    let expected = env.step(&Action::F32(vec![-0.4])).unwrap().obs;
    let mut other = CompassGait::new(CompassGaitConfig::default()).unwrap();
    other.set_state(&snapshot).unwrap();
    assert_eq!(other.step(&Action::F32(vec![-0.4])).unwrap().obs, expected);
    assert!(other.set_state(&[0.0; 4]).is_err());
}

#[test]
fn return_map_env_is_the_step_to_step_map() {
    let params = CompassGaitParams::default();
    // without slope noise and with u = 0, an episode started on the gait stays on it
    let mut env = CompassGaitReturnMap::new(ReturnMapConfig {
        slope_noise: 0.0,
        ..ReturnMapConfig::default()
    })
    .unwrap();
    let target = env.target();
    env.set_state(&compass_gait::from_section(&target, 3f64.to_radians()))
        .unwrap();
    for _ in 0..5 {
        let step = env.step(&Action::F32(vec![0.0])).unwrap();
        assert!(step.reward > -1e-20, "{}", step.reward);
    }
    // a step is one walking step with the torque held
    let slope = 3f64.to_radians();
    let start = compass_gait::from_section(&[-0.23, 1.05, 0.45], slope);
    env.set_state(&start).unwrap();
    let obs = env.step(&Action::F32(vec![0.5])).unwrap().obs;
    let expected = walking_step(&params, slope, &start, 0.5)
        .unwrap()
        .post_impact;
    let expected: Vec<f32> = compass_gait::section(&expected)
        .iter()
        .map(|&v| v as f32)
        .collect();
    assert_eq!(obs, expected);
    // with the default slope noise the passive walker gets kicked off the gait, and a fall
    // costs −10 and ends the episode
    let mut noisy = CompassGaitReturnMap::new(ReturnMapConfig::default()).unwrap();
    noisy.reset(Some(0));
    let step = noisy.step(&Action::F32(vec![0.0])).unwrap();
    assert!(step.reward < 0.0);
    noisy.reset(Some(0));
    let fall = (0..100)
        .map(|_| noisy.step(&Action::F32(vec![2.0])).unwrap())
        .find(|s| s.terminated || s.truncated)
        .unwrap();
    assert!(fall.terminated && fall.reward == -10.0, "{fall:?}");
}

#[test]
fn bad_configs_are_errors() {
    let bad_slope = CompassGaitConfig {
        slope: -0.1,
        ..CompassGaitConfig::default()
    };
    assert!(CompassGait::new(bad_slope).is_err());
    let bad_mass = CompassGaitConfig {
        params: CompassGaitParams {
            hip_mass: f64::NAN,
            ..CompassGaitParams::default()
        },
        ..CompassGaitConfig::default()
    };
    assert!(CompassGait::new(bad_mass).is_err());
    assert!(
        CompassGaitReturnMap::new(ReturnMapConfig {
            slope_noise: 1.0,
            ..ReturnMapConfig::default()
        })
        .is_err()
    );
}
