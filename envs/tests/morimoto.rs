//! The Morimoto et al. bipeds (walkers.md §11): the paper's physical parameters, the
//! controller's pieces (quintic plans, the stance hip's trunk stabilisation, one decision per
//! half-cycle, frequency adaptation), and that foot placement controls the walk.

use envs::morimoto::{
    ACTION_RANGE, FOOT_RADIUS, Links, MorimotoBiped, MorimotoConfig, Quintic, STANDING_HEIGHT,
    Side, biped_model,
};
use envs::{Action, Env};

fn biped(links: Links) -> MorimotoBiped {
    MorimotoBiped::new(MorimotoConfig::new(links))
}

#[test]
fn the_papers_masses_lengths_and_inertias() {
    let three = biped_model(Links::Three);
    let masses: Vec<f64> = three.bodies.iter().map(|b| b.mass).collect();
    assert_eq!(masses, [2.0, 0.8, 0.8]);
    let inertias: Vec<f64> = three.bodies.iter().map(|b| b.inertia).collect();
    assert_eq!(inertias, [1.0e-4, 1.0e-2, 1.0e-2]);
    let five = biped_model(Links::Five);
    let masses: Vec<f64> = five.bodies.iter().map(|b| b.mass).collect();
    assert_eq!(masses, [2.0, 0.64, 0.15, 0.64, 0.15]);
    let inertias: Vec<f64> = five.bodies.iter().map(|b| b.inertia).collect();
    assert_eq!(inertias, [1.0e-4, 6.9e-4, 1.4e-4, 6.9e-4, 1.4e-4]);
    for model in [&three, &five] {
        // standing: hip at L + r_f, trunk COM 5 mm above it, link COMs at mid-length
        let kin = model.kinematics(&model.qpos0);
        assert_eq!(kin.pivot[0], [0.0, STANDING_HEIGHT]);
        assert!((kin.com[0][1] - STANDING_HEIGHT - 0.005).abs() < 1e-15);
        for (b, body) in model.bodies.iter().enumerate().skip(1) {
            let link_bottom = if model.bodies.len() == 3 || b % 2 == 0 {
                FOOT_RADIUS
            } else {
                kin.pivot[b][1] - 0.2
            };
            let mid = 0.5 * (kin.pivot[b][1] + link_bottom);
            assert!(
                (kin.com[b][1] - mid).abs() < 1e-12,
                "{} COM {:?}",
                body.name,
                kin.com[b]
            );
        }
        // every foot sphere rests on the floor in the reference pose; only the feet collide
        let feet: Vec<usize> = (0..model.capsules.len())
            .filter(|c| !model.contactless.contains(c))
            .collect();
        assert_eq!(feet.len(), 2);
        for c in feet {
            let cap = &model.capsules[c];
            assert_eq!(
                (cap.a, cap.b, cap.radius),
                ([0.0, FOOT_RADIUS], [0.0, FOOT_RADIUS], FOOT_RADIUS)
            );
        }
    }
}

/// Minimum-jerk plans meet their boundary conditions, and the derivatives are those of the
/// position (finite differences).
#[test]
fn quintic_plans_meet_their_boundary_conditions() {
    let plan = Quintic::new(0.5, [0.1, -0.4, 2.0], 1.0, 0.45);
    let [p, v, a] = plan.eval(0.5);
    assert!((p - 0.1).abs() < 1e-15 && (v + 0.4).abs() < 1e-15 && (a - 2.0).abs() < 1e-15);
    let [p, v, a] = plan.eval(1.0 - 1e-12);
    assert!(
        (p - 0.45).abs() < 1e-9 && v.abs() < 1e-9 && a.abs() < 1e-8,
        "{p} {v} {a}"
    );
    assert_eq!(plan.eval(1.3), [plan.eval(1.0)[0], 0.0, 0.0]);
    for s in [0.55, 0.7, 0.93] {
        let h = 1e-6;
        let [p, v, a] = plan.eval(s);
        let dp = (plan.eval(s + h)[0] - plan.eval(s - h)[0]) / (2.0 * h);
        let dv = (plan.eval(s + h)[1] - plan.eval(s - h)[1]) / (2.0 * h);
        assert!((dp - v).abs() < 1e-7 && (dv - a).abs() < 1e-6, "{s}: {p}");
    }
}

/// A standing state with the trunk pitched by `pitch` and both legs vertical, feet on the
/// floor, at rest; right stance, the swing hip's plan held at 0 (its upright-posture angle,
/// so that it does not hold the tilt through the other planted leg), the oscillator stopped.
fn standing_tilted(env: &mut MorimotoBiped, pitch: f64) {
    let nv = env.model().nv();
    let mut q = env.model().qpos0.clone();
    q[2] = pitch;
    // legs vertical in the world: Θ_leg = Θ_trunk − q_hip = 0 (knees at 0.05 for the five-link)
    let hips = if nv == 5 { [3, 4] } else { [3, 5] };
    for &h in &hips {
        q[h] = pitch;
        if nv == 7 {
            q[h + 1] = 0.05;
        }
    }
    let controller = |q: &[f64]| {
        let mut s = q.to_vec();
        s.extend(vec![0.0; nv]);
        // φ, ω̂, stance right, time, last touchdown, placement, decided, swing touching,
        // swing contact off, plan (s0, s1, coefficients); ω̂ = 0 stops the oscillator, so the
        // half-cycle's plans (the five-link's swing knee) hold still
        s.extend([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 1.0, 1.0, 0.0, 0.0, 0.0]);
        s.extend([0.0; 6]);
        s
    };
    env.set_state(&controller(&q)).unwrap();
    q[1] -= env.foot(Side::Right)[1] - FOOT_RADIUS;
    env.set_state(&controller(&q)).unwrap();
}

/// walkers.md §11.4's unit test: the stance hip's servo is −K_p·Θ_trunk, so a trunk tilted
/// by 0.1 rad with the feet planted returns upright.
#[test]
fn the_stance_hip_rights_a_tilted_trunk() {
    for links in [Links::Three, Links::Five] {
        let mut env = biped(links);
        standing_tilted(&mut env, 0.1);
        assert_eq!(env.qpos()[2], 0.1);
        // the trunk's servo acts within tens of milliseconds, while the standing robot, an
        // inverted pendulum on its feet, topples only slowly: look at 0.1–0.15 s (by 0.5 s
        // the five-link, its knees bent, visibly tips over as a whole)
        let mut worst_late: f64 = 0.0;
        for k in 0..300 {
            env.simulate_one_step();
            if k >= 200 {
                worst_late = worst_late.max(env.qpos()[2].abs());
            }
        }
        let pitch = worst_late;
        println!("{links:?}: |pitch| ≤ {pitch:.2e} over 0.1–0.15 s");
        assert!(
            pitch.abs() < 0.01,
            "{links:?}: pitch {pitch} over 0.1–0.15 s"
        );
        assert!(
            env.qpos()[1] > 0.95 * STANDING_HEIGHT,
            "{links:?} sank to {}",
            env.qpos()[1]
        );
    }
}

/// The foot-placement policy u = 0.4 − 2·d − ḋ (found by a grid search on seeds 0–9) walks the
/// three-link biped for the whole episode on unseen seeds, while the constant nominal
/// placement mostly falls: the decisions control the walk. Every decision is at a Poincaré
/// section (s = 1/2) or at a touchdown that came first (s = 0), one per half-cycle, and ω̂
/// adapts within its clamp.
#[test]
fn foot_placement_walks_the_three_link_biped() {
    // 60 decisions (about 30 s of walking) keep the test short; the full 200 hold as well
    let mut env = MorimotoBiped::new(MorimotoConfig {
        max_episode_steps: Some(60),
        ..MorimotoConfig::new(Links::Three)
    });
    let episode = |env: &mut MorimotoBiped, seed: u64, policy: &dyn Fn(&[f32]) -> f32| {
        let mut obs = env.reset(Some(seed));
        let (mut decisions, mut distance) = (0, 0.0);
        let x0 = env.qpos()[0];
        loop {
            let s = env.step(&Action::F32(vec![policy(&obs)])).unwrap();
            decisions += 1;
            let half = env.half_cycle();
            assert!(
                s.terminated || half == 0.0 || (0.5..0.51).contains(&half),
                "decision at s = {half}"
            );
            let omega = env.omega();
            assert!((std::f64::consts::PI / 0.6..=std::f64::consts::PI / 0.15).contains(&omega));
            obs = s.obs;
            if s.terminated || s.truncated {
                distance += env.qpos()[0] - x0;
                return (decisions, s.terminated, distance);
            }
        }
    };
    let placement = |obs: &[f32]| 0.4 - 2.0 * obs[0] - obs[1];
    let (mut walked, mut nominal_walked) = (0, 0);
    for seed in 100..106 {
        let (decisions, fell, distance) = episode(&mut env, seed, &placement);
        println!("seed {seed}: {decisions} decisions, fell {fell}, {distance:.2} m");
        if !fell {
            assert_eq!(decisions, 60);
            assert!(distance > 5.0, "walked only {distance} m");
            walked += 1;
        }
        let (_, fell, _) = episode(&mut env, seed, &|_| 0.3);
        nominal_walked += usize::from(!fell);
    }
    assert!(
        walked >= 5,
        "the placement policy walked {walked} of 6 episodes"
    );
    assert!(
        nominal_walked <= 3,
        "the constant placement walked {nominal_walked} of 6"
    );
}

#[test]
fn rules_determinism_and_state_round_trip() {
    for links in [Links::Three, Links::Five] {
        let mut env = biped(links);
        env.reset(Some(4));
        let before = env.state();
        assert!(env.step(&Action::F32(vec![f32::NAN])).is_err());
        assert!(env.step(&Action::F32(vec![0.3, 0.3])).is_err());
        assert_eq!(env.state(), before, "a rejected action changes nothing");
        // clipping: 5 rad places like 0.6
        let run = |env: &mut MorimotoBiped, u: f32| {
            env.reset(Some(4));
            (0..3)
                .map(|_| env.step(&Action::F32(vec![u])).unwrap().obs)
                .last()
                .unwrap()
        };
        assert_eq!(run(&mut env, 5.0), run(&mut env, ACTION_RANGE.1 as f32));
        assert_eq!(
            run(&mut env, 0.3),
            run(&mut env, 0.3),
            "same seed, same result"
        );
        // set_state mid-episode continues exactly
        env.reset(Some(9));
        env.step(&Action::F32(vec![0.35])).unwrap();
        let snapshot = env.state();
        let expected: Vec<_> = (0..2)
            .map(|_| env.step(&Action::F32(vec![0.3])).unwrap())
            .collect();
        let mut other = biped(links);
        other.set_state(&snapshot).unwrap();
        let got: Vec<_> = (0..2)
            .map(|_| other.step(&Action::F32(vec![0.3])).unwrap())
            .collect();
        assert_eq!(got, expected);
        let mut bad = snapshot.clone();
        bad[2 * env.model().nv() + 6] = 0.5;
        assert!(other.set_state(&bad).is_err(), "a flag must be 0 or 1");
        // a fall costs −1 and ends the episode
        env.reset(Some(1));
        let last = (0..200)
            .map(|_| env.step(&Action::F32(vec![0.0])).unwrap())
            .find(|s| s.terminated || s.truncated)
            .unwrap();
        assert!(
            last.terminated && last.reward == -1.0,
            "{links:?}: {last:?}"
        );
    }
}

/// The slope tilts gravity in the planar core: in free flight (no contact, no damping, RK4)
/// the tilted potential Σ m (g cos θ z − g sin θ x) plus the kinetic energy is conserved, and
/// the trunk drifts downhill (+x) at g sin θ; level ground keeps gravity_x exactly 0.
#[test]
fn slope_tilts_gravity_and_conserves_energy() {
    let level = MorimotoBiped::new(MorimotoConfig::new(Links::Three));
    assert_eq!(level.model().gravity_x, 0.0);
    assert_eq!(level.model().gravity, 9.81);
    let theta = 4f64.to_radians();
    let env = MorimotoBiped::new(MorimotoConfig {
        slope: theta,
        ..MorimotoConfig::new(Links::Three)
    });
    let mut m = env.model().clone();
    assert!((m.gravity_x - 9.81 * theta.sin()).abs() < 1e-15);
    m.integrator = envs::planar::Integrator::Rk4;
    for d in &mut m.dofs {
        d.damping = 0.0;
    }
    let inv = m.inverse_weights();
    let mut q = m.qpos0.clone();
    q[1] = 2.0;
    q[3] = 0.3;
    q[4] = -0.2;
    let mut v = vec![0.0; m.nv()];
    v[0] = 0.1;
    v[3] = 1.0;
    v[4] = -0.5;
    let (k0, p0) = m.energies(&q, &v);
    let ctrl = vec![0.0; m.nu()];
    let mass: f64 = m.bodies.iter().map(|b| b.mass).sum();
    let momentum = |q: &[f64], v: &[f64]| {
        // total x momentum from finite differences of the mass-weighted COM position
        let com_x = |q: &[f64]| {
            let kin = m.kinematics(q);
            m.bodies
                .iter()
                .zip(&kin.com)
                .map(|(b, c)| b.mass * c[0])
                .sum::<f64>()
        };
        let h = 1e-7;
        let qp: Vec<f64> = q.iter().zip(v).map(|(q, v)| q + h * v).collect();
        let qm: Vec<f64> = q.iter().zip(v).map(|(q, v)| q - h * v).collect();
        (com_x(&qp) - com_x(&qm)) / (2.0 * h)
    };
    let p_start = momentum(&q, &v);
    let steps = 400;
    for _ in 0..steps {
        m.step(&mut q, &mut v, &ctrl, &inv);
    }
    let (k1, p1) = m.energies(&q, &v);
    assert!(
        ((k1 + p1) - (k0 + p0)).abs() < 1e-6,
        "energy drifted: {} → {}",
        k0 + p0,
        k1 + p1
    );
    let t = steps as f64 * m.timestep;
    let accel = (momentum(&q, &v) - p_start) / (mass * t);
    assert!(
        (accel - 9.81 * theta.sin()).abs() < 1e-4,
        "COM x acceleration {accel}"
    );
}

/// `adapt=false` keeps ω̂ at its initial π/0.3 rad/s through touchdowns; with adaptation it
/// moves; the registry rejects a bad slope in one line naming the option.
#[test]
fn fixed_frequency_and_options() {
    for adapt in [false, true] {
        let mut env = MorimotoBiped::new(MorimotoConfig {
            adapt,
            ..MorimotoConfig::new(Links::Three)
        });
        let mut obs = env.reset(Some(3));
        for _ in 0..8 {
            let s = env
                .step(&Action::F32(vec![0.4 - 2.0 * obs[0] - obs[1]]))
                .unwrap();
            obs = s.obs;
            if s.terminated {
                break;
            }
        }
        let fixed = env.omega() == std::f64::consts::PI / 0.3;
        assert_eq!(fixed, !adapt, "adapt={adapt}: ω̂ = {}", env.omega());
    }
    let spec = envs::EnvSpec::parse("morimoto3:slope_deg=4,adapt=false").unwrap();
    assert!(spec.build_env().is_ok());
    for bad in ["morimoto3:slope_deg=45", "morimoto5:adapt=maybe"] {
        let err = envs::EnvSpec::parse(bad)
            .and_then(|s| s.build_env().map(|_| ()))
            .unwrap_err()
            .to_string();
        assert!(!err.contains('\n'), "{err}");
        assert!(err.contains("slope_deg") || err.contains("adapt"), "{err}");
    }
}
