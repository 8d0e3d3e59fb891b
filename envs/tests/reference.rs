//! The classic environments against Gymnasium's recorded data (tests/data, see its README):
//! derivative rows, single steps from set states, and closed-loop replays of whole episodes.
//! Tolerances (the issue's): derivatives and single steps 1e-12 absolute, every step of a
//! closed-loop episode 1e-9, observations exact after f32 rounding, rewards, flags, lengths
//! and returns exact. In fact every row and replay agrees bit for bit (the deviations printed
//! are 0): the envs use the C library's sin/cos/pow as the reference does (`envs::math`).

use envs::acrobot::derivatives;
use envs::{
    Acrobot, AcrobotConfig, AcrobotVariant, Action, CartPole, CartPoleConfig, Env, Integrator,
    Pendulum, PendulumConfig,
};
use serde_json::Value;

fn rows(path: &str) -> Vec<Value> {
    let full = format!("{}/tests/data/{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&full)
        .unwrap_or_else(|e| panic!("{full}: {e}"))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_dev(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn assert_obs(id: &str, got: &[f32], want: &Value) {
    let want: Vec<f32> = f64s(want).iter().map(|&v| v as f32).collect();
    assert_eq!(got, &want[..], "{id}: observation");
}

fn variant(v: &Value) -> AcrobotVariant {
    match v.as_str() {
        Some("nips") => AcrobotVariant::Nips,
        _ => AcrobotVariant::Book,
    }
}

#[test]
fn acrobot_derivatives() {
    let mut worst = 0.0f64;
    for r in rows("acrobot/derivs.jsonl") {
        let s = f64s(&r["state"]);
        let d = derivatives(
            [s[0], s[1], s[2], s[3]],
            r["torque"].as_f64().unwrap(),
            variant(&r["variant"]),
        );
        worst = worst.max(max_dev(&d, &f64s(&r["dsdt"])));
    }
    assert!(worst <= 1e-12, "max deviation {worst:e}");
    eprintln!("acrobot derivs: max deviation {worst:e}");
}

/// Steps `env` from each row's `state_before` with its action.
fn single_steps(env: &mut dyn Env, file: &str, action: impl Fn(&Value) -> Action) -> usize {
    let mut worst = 0.0f64;
    let rs = rows(file);
    for r in &rs {
        let id = r["id"].as_str().unwrap();
        env.set_state(&f64s(&r["state_before"])).unwrap();
        let step = env.step(&action(r)).unwrap();
        worst = worst.max(max_dev(&env.state(), &f64s(&r["state_after"])));
        assert_obs(id, &step.obs, &r["obs"]);
        assert_eq!(step.reward, r["reward"].as_f64().unwrap(), "{id}: reward");
        assert_eq!(
            step.terminated,
            r["terminated"].as_bool().unwrap(),
            "{id}: terminated"
        );
    }
    assert!(worst <= 1e-12, "{file}: max state deviation {worst:e}");
    eprintln!("{file}: {} rows, max state deviation {worst:e}", rs.len());
    rs.len()
}

fn discrete(r: &Value) -> Action {
    Action::Discrete(r["action"].as_u64().unwrap() as usize)
}

#[test]
fn acrobot_single_steps() {
    let mut book = Acrobot::new(AcrobotConfig::default()).unwrap();
    assert_eq!(
        single_steps(&mut book, "acrobot/single_step.jsonl", discrete),
        351
    );
    let mut nips = Acrobot::new(AcrobotConfig {
        variant: AcrobotVariant::Nips,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(
        single_steps(&mut nips, "acrobot/single_step_nips.jsonl", discrete),
        120
    );
}

#[test]
fn cartpole_single_steps() {
    let mut euler = CartPole::new(CartPoleConfig::default());
    assert_eq!(
        single_steps(&mut euler, "cartpole/single_step.jsonl", discrete),
        208
    );
    let mut semi = CartPole::new(CartPoleConfig {
        integrator: Integrator::SemiImplicitEuler,
        ..Default::default()
    });
    single_steps(
        &mut semi,
        "cartpole/single_step_semi_implicit.jsonl",
        discrete,
    );
    // the Sutton–Barto reward on the same rows: 0 per step, −1 on termination
    let mut sb = CartPole::new(CartPoleConfig {
        sutton_barto_reward: true,
        ..Default::default()
    });
    for r in rows("cartpole/single_step.jsonl") {
        sb.set_state(&f64s(&r["state_before"])).unwrap();
        let s = sb.step(&discrete(&r)).unwrap();
        assert_eq!(s.reward, r["reward_sutton_barto"].as_f64().unwrap());
    }
}

fn pendulum_action(r: &Value) -> Action {
    let a = f64s(&r["action"]);
    match r["action_dtype"].as_str().unwrap() {
        "float32" => Action::F32(a.iter().map(|&v| v as f32).collect()),
        _ => Action::F64(a),
    }
}

#[test]
fn pendulum_single_steps() {
    let mut env = Pendulum::new(PendulumConfig::default()).unwrap();
    let n = single_steps(&mut env, "pendulum/single_step.jsonl", pendulum_action);
    assert!(n > 100);
    for r in rows("pendulum/single_step.jsonl") {
        assert_eq!(
            Pendulum::applied_torque(&pendulum_action(&r)),
            r["torque"].as_f64().unwrap(),
            "{}: torque",
            r["id"]
        );
    }
}

/// Replays every recorded episode from its initial state with its actions.
fn episodes(
    file: &str,
    make: impl Fn(&Value) -> Box<dyn Env>,
    action: impl Fn(&Value, &Value) -> Action,
) {
    let mut worst = 0.0f64;
    let eps = rows(file);
    for e in &eps {
        let id = e["id"].as_str().unwrap();
        let mut env = make(e);
        env.set_state(&f64s(&e["initial_state"])).unwrap();
        let steps = e["steps"].as_array().unwrap();
        assert_eq!(steps.len() as u64, e["length"].as_u64().unwrap());
        let mut ret = 0.0;
        for (t, s) in steps.iter().enumerate() {
            let step = env.step(&action(e, &s[0])).unwrap();
            worst = worst.max(max_dev(&env.state(), &f64s(&s[1])));
            assert_obs(&format!("{id} step {t}"), &step.obs, &s[2]);
            assert_eq!(step.reward, s[3].as_f64().unwrap(), "{id} step {t}: reward");
            assert_eq!(
                (step.terminated, step.truncated),
                (s[4].as_bool().unwrap(), s[5].as_bool().unwrap()),
                "{id} step {t}: flags"
            );
            ret += step.reward;
        }
        assert_eq!(ret, e["return"].as_f64().unwrap(), "{id}: return");
        // the episode is over: another step is an error, not a silent continuation
        assert!(
            env.step(&action(e, &steps[0][0])).is_err(),
            "{id}: stepping past the end must fail"
        );
    }
    assert!(
        worst <= 1e-9,
        "{file}: max closed-loop state deviation {worst:e}"
    );
    eprintln!(
        "{file}: {} episodes, max closed-loop state deviation {worst:e}",
        eps.len()
    );
}

#[test]
fn acrobot_episodes() {
    episodes(
        "acrobot/episodes.jsonl",
        |e| {
            Box::new(
                Acrobot::new(AcrobotConfig {
                    variant: variant(&e["variant"]),
                    ..Default::default()
                })
                .unwrap(),
            )
        },
        |_, a| Action::Discrete(a.as_u64().unwrap() as usize),
    );
}

#[test]
fn cartpole_episodes() {
    episodes(
        "cartpole/episodes.jsonl",
        |e| {
            let sutton_barto_reward = e["sutton_barto_reward"].as_bool().unwrap_or(false);
            Box::new(CartPole::new(CartPoleConfig {
                sutton_barto_reward,
                ..Default::default()
            }))
        },
        |_, a| Action::Discrete(a.as_u64().unwrap() as usize),
    );
}

#[test]
fn pendulum_episodes() {
    episodes(
        "pendulum/episodes.jsonl",
        |e| {
            Box::new(
                Pendulum::new(PendulumConfig {
                    g: e["g"].as_f64().unwrap_or(10.0),
                    ..Default::default()
                })
                .unwrap(),
            )
        },
        |e, a| {
            let v = f64s(a);
            match e["action_dtype"].as_str().unwrap() {
                "float32" => Action::F32(v.iter().map(|&x| x as f32).collect()),
                _ => Action::F64(v),
            }
        },
    );
}
