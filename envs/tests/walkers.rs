//! The walker tasks' interface (walkers.md §9): spaces, observation layout and clipping, the
//! reward terms, termination and truncation, bad actions, determinism.

use envs::EnvSpec;
use envs::core::{Action, Env};
use envs::walkers::{Walker, WalkerKind};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

#[test]
fn spaces_observations_and_reward_terms_follow_gymnasium_v4() {
    for (kind, obs_dim, nu) in [
        (WalkerKind::Hopper, 11, 3),
        (WalkerKind::Walker2d, 17, 6),
        (WalkerKind::HalfCheetah, 17, 6),
    ] {
        let mut env = Walker::new(kind, Some(1000));
        let obs = env.reset(Some(3));
        assert_eq!(obs.len(), obs_dim, "{kind:?}");
        assert_eq!(
            env.action_space()
                .sample(&mut Xoshiro256PlusPlus::seed_from_u64(1))
                .to_f64()
                .len(),
            nu
        );
        // observation = qpos[1..] ++ qvel
        let q = env.qpos().to_vec();
        assert_eq!(obs[0], q[1] as f32);
        // an out-of-range action: the simulator clamps it, the control cost uses it as given
        let a = vec![2.0; nu];
        let x0 = env.qpos()[0];
        let s = env.step(&Action::F64(a)).unwrap();
        let info = env.info().clone();
        let norm2 = 4.0 * nu as f64;
        let (w, healthy) = if kind == WalkerKind::HalfCheetah {
            (0.1, 0.0)
        } else {
            (1e-3, 1.0)
        };
        assert!((info.reward_ctrl + w * norm2).abs() < 1e-12);
        assert!((info.x_velocity - (env.qpos()[0] - x0) / env.dt()).abs() < 1e-12);
        assert!((s.reward - (info.x_velocity + healthy - w * norm2)).abs() < 1e-12);
        // bad actions are errors naming the env
        for bad in [
            Action::F64(vec![f64::NAN; nu]),
            Action::F64(vec![0.0; nu + 1]),
            Action::Discrete(0),
        ] {
            let e = env.step(&bad).expect_err("must be refused").to_string();
            assert!(e.contains(kind.gym_name()), "{e}");
        }
    }
}

fn episode(spec: &str, seed: u64) -> Vec<(Vec<f32>, f64, bool, bool)> {
    let mut env = EnvSpec::parse(spec).unwrap().build_env().unwrap();
    env.reset(Some(seed));
    let mut out = Vec::new();
    let nu = env
        .action_space()
        .sample(&mut Xoshiro256PlusPlus::seed_from_u64(0))
        .to_f64()
        .len();
    for t in 0..2000 {
        let a: Vec<f64> = (0..nu)
            .map(|j| 0.8 * ((t * (j + 1)) as f64 * 0.07).sin())
            .collect();
        let s = env.step(&Action::F64(a)).unwrap();
        let end = s.terminated || s.truncated;
        out.push((s.obs, s.reward, s.terminated, s.truncated));
        if end {
            break;
        }
    }
    out
}

#[test]
fn episodes_are_deterministic_terminate_and_truncate() {
    for spec in ["hopper", "walker2d", "halfcheetah:max_steps=300"] {
        let a = episode(spec, 5);
        assert_eq!(
            a,
            episode(spec, 5),
            "{spec}: same seed, same episode bit for bit"
        );
        assert_ne!(a, episode(spec, 6), "{spec}: the seed matters");
        let last = a.last().unwrap();
        if spec.starts_with("halfcheetah") {
            assert_eq!(a.len(), 300);
            assert!(
                last.3 && !last.2,
                "the cheetah is truncated, never terminated"
            );
        } else {
            assert!(last.2, "{spec}: falls over within the episode");
            // the healthy reward is paid on the terminating step too: reward − x_velocity ≈ 1 − cost
            assert!(a.iter().all(|s| s.1 > -50.0));
        }
    }
}
