//! # An environment of your own, behind the delay layer
//!
//! A small Gymnasium-style task — a point mass on a rail to be brought to rest at the origin
//! (a double integrator, the textbook case where a sensor delay hurts) — written against the
//! `envs::Env` trait, registered so that env specs name it (`point-mass:delay=3,friction=0.2`),
//! checked against the contract every delayrl env keeps (`envs::contract`: seeding, spaces,
//! time limits, invalid actions, `set_state`), and trained on with a built-in algorithm behind
//! a 3-step observation delay.
//!
//! ```sh
//! cargo run --release --example custom_env                 # check, then train a-sac on it
//! cargo run --release --example custom_env -- check-env --env point-mass
//! cargo run --release --example custom_env -- train --algo bpql --env point-mass:delay=3 --out runs/pm
//! ```

use std::process::ExitCode;

use envs::core::{EpisodeClock, Step, check_continuous, check_state};
use envs::registry::{EnvInfo, EnvOption, register_env};
use envs::{Action, Env, EnvError, EnvSpec, Space};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// Time step (s).
const DT: f64 = 0.1;
/// Position and velocity bounds (m, m/s): the rail's ends stop the mass.
const X_MAX: f64 = 2.0;
const V_MAX: f64 = 2.0;

/// x'' = u − c·x' on a rail, u ∈ [−1, 1]; reward −(x² + 0.1·v² + 0.01·u²) per step.
pub struct PointMass {
    /// Position and velocity, the full Markov state.
    x: f64,
    v: f64,
    /// Viscous friction c (1/s).
    friction: f64,
    rng: Xoshiro256PlusPlus,
    /// The time limit and the "call reset first" guard, shared by every env.
    clock: EpisodeClock,
}

impl PointMass {
    /// A point mass with friction `c` and an episode limit of `max_steps`.
    pub fn new(friction: f64, max_steps: usize) -> Result<Self, EnvError> {
        if !(friction >= 0.0 && friction.is_finite()) {
            return Err(EnvError::InvalidConfig {
                env: "point-mass".into(),
                message: format!("option friction: {friction} must be a number >= 0"),
            });
        }
        Ok(PointMass {
            x: 0.0,
            v: 0.0,
            friction,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(Some(max_steps)),
        })
    }
}

impl Env for PointMass {
    fn name(&self) -> &str {
        "PointMass-v0"
    }
    fn observation_space(&self) -> Space {
        Space::Box {
            low: vec![-X_MAX, -V_MAX],
            high: vec![X_MAX, V_MAX],
        }
    }
    fn action_space(&self) -> Space {
        Space::symmetric(1.0, 1)
    }
    /// Gymnasium's `reset(seed=...)`: a seed reseeds the env's own generator; the start is
    /// uniform in x ∈ [−1, 1], at rest.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.x = self.rng.random_range(-1.0..1.0);
        self.v = 0.0;
        self.clock.reset();
        vec![self.x as f32, self.v as f32]
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        // refuse before changing anything: a bad action is a clear error, the state intact
        self.clock.check(self.name())?;
        check_continuous(self.name(), action, 1)?;
        let u = action.to_f64()[0].clamp(-1.0, 1.0);
        let reward = -(self.x * self.x + 0.1 * self.v * self.v + 0.01 * u * u);
        // semi-implicit Euler
        self.v = (self.v + DT * (u - self.friction * self.v)).clamp(-V_MAX, V_MAX);
        self.x += DT * self.v;
        if self.x.abs() > X_MAX {
            // the rail's end stop
            self.x = self.x.clamp(-X_MAX, X_MAX);
            self.v = 0.0;
        }
        let truncated = self.clock.tick(false);
        Ok(Step {
            obs: vec![self.x as f32, self.v as f32],
            reward,
            terminated: false,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        vec![self.x, self.v]
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(self.name(), state, 2)?;
        if state[0].abs() > X_MAX || state[1].abs() > V_MAX {
            return Err(EnvError::InvalidState {
                env: self.name().into(),
                message: format!("{state:?} is off the rail (|x| <= {X_MAX}, |v| <= {V_MAX})"),
            });
        }
        (self.x, self.v) = (state[0], state[1]);
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.clock.limit
    }
}

/// Makes `point-mass` an env spec: its options, and how a parsed spec builds it. The delay
/// options (`delay`, `action_delay`, `stochastic`, `start`, …) come with every env.
fn register() -> Result<(), EnvError> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let info = || EnvInfo {
        name: "point-mass",
        summary: "a point mass on a rail to bring to rest at 0 (examples/custom_env.rs)",
        options: vec![
            EnvOption {
                key: "friction",
                default: "0.1",
                doc: "viscous friction (1/s)",
            },
            EnvOption {
                key: "max_steps",
                default: "200",
                doc: "time limit",
            },
        ],
    };
    fn build(spec: &EnvSpec) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(PointMass::new(
            spec.option("friction", 0.1)?,
            spec.option("max_steps", 200)?,
        )?))
    }
    ONCE.get_or_init(|| register_env(info(), build).map_err(|e| e.to_string()))
        .clone()
        .map_err(|message| EnvError::InvalidConfig {
            env: "point-mass".into(),
            message,
        })
}

/// The return of a fixed action schedule over one seeded episode of `spec` (the delay layer
/// included): the baselines a trained policy is read against.
fn fixed_return(spec: &str, seed: u64, policy: impl Fn(usize) -> f32) -> f64 {
    let mut env = EnvSpec::parse(spec).unwrap().build_agent_env().unwrap();
    env.reset(Some(seed));
    let (mut ret, mut t) = (0.0, 0);
    loop {
        let (_, r, terminated, truncated) = env.step(&Action::F32(vec![policy(t)])).unwrap();
        ret += r;
        t += 1;
        if terminated || truncated {
            return ret;
        }
    }
}

fn main() -> ExitCode {
    if let Err(e) = register() {
        eprintln!("custom_env: {e}");
        return ExitCode::from(2);
    }
    let args: Vec<String> = std::env::args().collect();
    if args.len() > 1 {
        return rl::cli::run(args); // the delayrl command line, point-mass included
    }
    // 1. the contract every env keeps
    let spec = EnvSpec::parse("point-mass").unwrap();
    let report = envs::contract::check_contract(&|| spec.build_env(), 0).unwrap();
    print!("{report}");
    if !report.passed() {
        return ExitCode::from(1);
    }
    // 2. behind a 3-step observation delay, A-SAC against doing nothing
    let idle: f64 = (0..10)
        .map(|s| fixed_return("point-mass:delay=3", s, |_| 0.0))
        .sum::<f64>()
        / 10.0;
    println!("doing nothing scores {idle:.1} on point-mass:delay=3");
    let out = std::env::temp_dir().join("delayrl-example-point-mass");
    let trained = || -> Result<f64, rl::RlError> {
        // SAC's preset is for Pendulum-sized budgets; this task needs a shorter warm-up and
        // smaller networks (what the test below runs)
        let mut cfg = rl::run::RunConfig::preset("a-sac", "point-mass:delay=3")?;
        cfg.set_total_steps(6_000);
        cfg.set_trainer("random_steps", 1_000);
        cfg.set_trainer("update_after", 1_000);
        cfg.set_trainer("eval_every", 2_000);
        cfg.set_agent("hidden", toml::Value::Array(vec![64.into(), 64.into()]));
        cfg.resolve()?;
        let summary =
            rl::run::execute(&cfg, &out, rl::run::OutMode::Force, rl::run::Progress::Bar)?;
        Ok(summary.final_eval_mean)
    };
    match trained() {
        Ok(ret) => {
            println!(
                "a-sac on point-mass:delay=3 after 6k steps: {ret:.1} (run folder {})",
                out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("custom_env: {e}");
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_point_mass_keeps_the_contract_behind_the_delay_layer_too() {
        register().unwrap();
        for spec in ["point-mass", "point-mass:friction=0.5,max_steps=50"] {
            let spec = EnvSpec::parse(spec).unwrap();
            let report = envs::contract::check_contract(&|| spec.build_env(), 1).unwrap();
            assert!(report.passed(), "{report}");
        }
        // the delay layer hands the agent the observation of 3 steps ago
        let mut plain = EnvSpec::parse("point-mass").unwrap().build_env().unwrap();
        let mut delayed = EnvSpec::parse("point-mass:delay=3")
            .unwrap()
            .build_agent_env()
            .unwrap();
        let mut truth = vec![plain.reset(Some(4))];
        delayed.reset(Some(4));
        for t in 0..10 {
            let a = Action::F32(vec![if t % 2 == 0 { 1.0 } else { -0.5 }]);
            truth.push(plain.step(&a).unwrap().obs);
            let (view, ..) = delayed.step(&a).unwrap();
            if t + 1 >= 3 {
                assert_eq!(
                    view.observed.as_slice(),
                    truth[t + 1 - 3].as_slice(),
                    "step {t}"
                );
            }
        }
        // bad options are one clear line
        let err = EnvSpec::parse("point-mass:friction=-1")
            .unwrap()
            .build_env()
            .err()
            .unwrap();
        assert_eq!(
            err.to_string(),
            "point-mass: option friction: -1 must be a number >= 0"
        );
        assert!(EnvSpec::parse("point-mass:mass=2").is_err());
    }

    /// Trained on through the shared loop: A-SAC behind a 3-step delay beats doing nothing
    /// (about −65 on average from the uniform start) by far, in 6k steps.
    #[test]
    fn a_sac_learns_to_park_the_point_mass_behind_a_3_step_delay() {
        register().unwrap();
        let out = std::env::temp_dir().join(format!("delayrl-example-pm-{}", std::process::id()));
        let config = out.with_extension("toml");
        std::fs::write(
            &config,
            "[trainer]\nrandom_steps = 1000\nupdate_after = 1000\neval_every = 2000\neval_episodes = 10\n\
             [agent]\nhidden = [64, 64]\n",
        )
        .unwrap();
        let code = rl::cli::run([
            "custom_env",
            "train",
            "--algo",
            "a-sac",
            "--env",
            "point-mass:delay=3",
            "--steps",
            "6000",
            "--seed",
            "2",
            "--quiet",
            "--force",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, ExitCode::SUCCESS);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let trained = summary["final_eval_mean"].as_f64().unwrap();
        let idle: f64 = (100..110)
            .map(|s| fixed_return("point-mass:delay=3", s, |_| 0.0))
            .sum::<f64>()
            / 10.0;
        println!("a-sac {trained:.1}, doing nothing {idle:.1}");
        assert!(
            trained > idle + 20.0,
            "a-sac {trained:.1} vs doing nothing {idle:.1}"
        );
        std::fs::remove_dir_all(&out).unwrap();
        std::fs::remove_file(&config).unwrap();
    }
}
