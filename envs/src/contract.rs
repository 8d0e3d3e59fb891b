//! The Gymnasium-shaped contract every [`Env`] keeps, as a check anyone can run on an env of
//! their own (`delayrl check-env --env SPEC` without reference files, the `custom_env`
//! example, and a test over every built-in env).
//!
//! What it checks, on fresh instances from `make` and seeded random actions:
//! - stepping before `reset` is [`EnvError::NeedsReset`];
//! - observations have the observation space's length, are finite and inside its bounds;
//!   rewards are finite;
//! - the same seed gives the same episode, bit for bit, on two instances and on one instance
//!   reset twice (`reset(Some(seed))` reseeds);
//! - an episode never outlasts the time limit, is truncated exactly at it unless it
//!   terminated, and stepping after its end is [`EnvError::NeedsReset`];
//! - invalid actions (NaN, wrong length, wrong kind, an index out of range) are errors that
//!   leave the state unchanged, and the env goes on afterwards;
//! - `set_state(state())` restores exactly that state, a state of the wrong length is an
//!   error, and a fresh instance steps from a set state (a set state is a reset to it);
//! - `noop_action`, where the env has one, is inside the action space.

use std::fmt;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::core::{Action, Env, EnvError, Space};

/// Episodes longer than this are cut short by the check (an env without a time limit).
const MAX_STEPS: usize = 2_000;

/// One named property and what was wrong with it, if anything.
#[derive(Clone, Debug, PartialEq)]
pub struct ContractCheck {
    /// What was checked, e.g. "same seed, same episode".
    pub name: &'static str,
    /// `None` if it held; otherwise the first violation found.
    pub failure: Option<String>,
}

/// What [`check_contract`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct ContractReport {
    /// The env's registered name.
    pub env: String,
    /// Every check, in the order run.
    pub checks: Vec<ContractCheck>,
}

impl ContractReport {
    /// True if every check held.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.failure.is_none())
    }
}

impl fmt::Display for ContractReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}:", self.env)?;
        for c in &self.checks {
            match &c.failure {
                None => writeln!(f, "    ok        {}", c.name)?,
                Some(why) => writeln!(f, "    VIOLATED  {}: {why}", c.name)?,
            }
        }
        Ok(())
    }
}

/// A uniformly random action of `space` ([`Space::sample`]).
fn random_action(space: &Space, rng: &mut Xoshiro256PlusPlus) -> Action {
    space.sample(rng)
}

/// Why `obs` is not a point of `space`, if it is not.
fn outside(obs: &[f32], space: &Space) -> Option<String> {
    let Space::Box { low, high } = space else {
        return Some("the observation space is discrete (observations are vectors)".into());
    };
    if obs.len() != low.len() {
        return Some(format!(
            "observation has {} values, the space {}",
            obs.len(),
            low.len()
        ));
    }
    obs.iter()
        .zip(low.iter().zip(high))
        .enumerate()
        .find_map(|(i, (&v, (&l, &h)))| {
            if !v.is_finite() {
                Some(format!("observation component {i} is {v}"))
            } else if (v as f64) < l || (v as f64) > h {
                Some(format!(
                    "observation component {i} = {v} outside [{l}, {h}]"
                ))
            } else {
                None
            }
        })
}

/// One recorded episode: observations, rewards and the flags of every step.
#[derive(PartialEq)]
struct Episode {
    observations: Vec<Vec<f32>>,
    rewards: Vec<f64>,
    ends: Vec<(bool, bool)>,
}

/// Runs one episode from `reset(Some(seed))` with seeded random actions; errors name the
/// step.
fn episode(env: &mut dyn Env, seed: u64) -> Result<Episode, String> {
    let space = env.action_space();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xAC71_0000);
    let mut ep = Episode {
        observations: vec![env.reset(Some(seed))],
        rewards: Vec::new(),
        ends: Vec::new(),
    };
    for t in 0..MAX_STEPS {
        let step = env
            .step(&random_action(&space, &mut rng))
            .map_err(|e| format!("step {t}: a valid action was refused: {e}"))?;
        ep.observations.push(step.obs);
        ep.rewards.push(step.reward);
        ep.ends.push((step.terminated, step.truncated));
        if step.terminated || step.truncated {
            break;
        }
    }
    Ok(ep)
}

/// The actions of `space` an env must refuse.
fn invalid_actions(space: &Space) -> Vec<Action> {
    match space {
        Space::Discrete(n) => vec![Action::Discrete(*n), Action::F32(vec![0.0])],
        Space::Box { low, .. } => {
            let mut nan = vec![0.0f32; low.len()];
            nan[0] = f32::NAN;
            vec![
                Action::F32(nan),
                Action::F32(vec![0.0; low.len() + 1]),
                Action::Discrete(0),
            ]
        }
    }
}

/// Checks the contract of the module docs on envs from `make` (called for every fresh
/// instance it needs), with episodes from `seed` and `seed + 1`.
pub fn check_contract(
    make: &dyn Fn() -> Result<Box<dyn Env>, EnvError>,
    seed: u64,
) -> Result<ContractReport, EnvError> {
    let mut env = make()?;
    let mut report = ContractReport {
        env: env.name().to_string(),
        checks: Vec::new(),
    };
    let mut record = |name: &'static str, failure: Option<String>| {
        report.checks.push(ContractCheck { name, failure })
    };
    let (obs_space, act_space) = (env.observation_space(), env.action_space());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);

    // before reset
    record(
        "stepping before reset is an error",
        match env.step(&random_action(&act_space, &mut rng)) {
            Err(EnvError::NeedsReset { .. }) => None,
            Err(e) => Some(format!("another error: {e}")),
            Ok(_) => Some("the step was taken".into()),
        },
    );

    // one episode, its observations and rewards
    let first = episode(env.as_mut(), seed);
    record(
        "observations inside the observation space, rewards finite",
        match &first {
            Err(e) => Some(e.clone()),
            Ok(ep) => ep
                .observations
                .iter()
                .enumerate()
                .find_map(|(t, o)| outside(o, &obs_space).map(|why| format!("step {t}: {why}")))
                .or_else(|| {
                    ep.rewards
                        .iter()
                        .position(|r| !r.is_finite())
                        .map(|t| format!("step {t}: reward {}", ep.rewards[t]))
                }),
        },
    );

    // the time limit and the end of an episode
    let limit = env.max_episode_steps();
    record(
        "episodes end at the time limit at the latest, truncated exactly there",
        match (&first, limit) {
            (Err(e), _) => Some(e.clone()),
            (Ok(ep), Some(n)) => {
                let len = ep.ends.len();
                let early_truncation = ep.ends[..len.saturating_sub(1)]
                    .iter()
                    .any(|&(te, tr)| te || tr);
                let (terminated, truncated) = ep.ends.last().copied().unwrap_or((false, false));
                if len > n {
                    Some(format!("{len} steps, the limit is {n}"))
                } else if early_truncation {
                    Some("an episode went on after a step flagged its end".into())
                } else if len == n && !terminated && !truncated {
                    Some(format!("not truncated at the limit ({n} steps)"))
                } else if len < n && truncated && !terminated {
                    Some(format!("truncated after {len} steps, before the limit {n}"))
                } else {
                    None
                }
            }
            (Ok(_), None) => None,
        },
    );
    let ended = first
        .as_ref()
        .is_ok_and(|ep| ep.ends.last().is_some_and(|&(te, tr)| te || tr));
    if ended {
        record(
            "stepping after the end is an error",
            match env.step(&random_action(&act_space, &mut rng)) {
                Err(EnvError::NeedsReset { .. }) => None,
                Err(e) => Some(format!("another error: {e}")),
                Ok(_) => Some("the step was taken".into()),
            },
        );
    }

    // seeding
    let again = episode(env.as_mut(), seed);
    let other = make().map(|mut e| episode(e.as_mut(), seed));
    record(
        "same seed, same episode (one instance reset again, and a fresh instance)",
        match (&first, &again, &other) {
            (Ok(a), Ok(b), Ok(Ok(c))) if a == b && a == c => None,
            (Ok(a), Ok(b), _) if a != b => {
                Some("reset(Some(seed)) again gave another episode".into())
            }
            (_, _, Err(e)) => Some(format!("a fresh instance failed to build: {e}")),
            (Err(e), _, _) | (_, Err(e), _) | (_, _, Ok(Err(e))) => Some(e.clone()),
            _ => Some("a fresh instance gave another episode".into()),
        },
    );

    // invalid actions
    env.reset(Some(seed + 1));
    let before = env.state();
    let mut failure = None;
    for action in invalid_actions(&act_space) {
        match env.step(&action) {
            Ok(_) => failure = Some(format!("the invalid action {action:?} was taken")),
            Err(_) if env.state() != before => {
                failure = Some(format!("the refused action {action:?} changed the state"))
            }
            Err(_) => {}
        }
        if failure.is_some() {
            break;
        }
    }
    if failure.is_none()
        && let Err(e) = env.step(&random_action(&act_space, &mut rng))
    {
        failure = Some(format!("after refused actions a valid one failed: {e}"));
    }
    record("invalid actions are errors and change nothing", failure);

    // the Markov state
    let state = env.state();
    record(
        "set_state(state()) restores that state; a wrong length is an error",
        match env.set_state(&state) {
            Err(e) => Some(format!("set_state of its own state failed: {e}")),
            Ok(()) if env.state() != state => Some("state() differs after set_state".into()),
            Ok(()) => {
                let longer = vec![0.0; state.len() + 1];
                env.set_state(&longer)
                    .is_ok()
                    .then(|| format!("a state of {} values was accepted", longer.len()))
            }
        },
    );

    // a fresh instance, never reset, set to a state and stepped
    record(
        "a fresh instance steps from a set state",
        match make() {
            Err(e) => Some(format!("a fresh instance failed to build: {e}")),
            Ok(mut fresh) => match fresh.set_state(&state) {
                Err(e) => Some(format!("set_state failed: {e}")),
                Ok(()) => fresh
                    .step(&random_action(&act_space, &mut rng))
                    .err()
                    .map(|e| format!("the step after set_state failed: {e}")),
            },
        },
    );

    // the no-op action
    if let Some(noop) = env.noop_action() {
        env.reset(Some(seed));
        record(
            "the no-op action is a valid action",
            env.step(&noop).err().map(|e| e.to_string()),
        );
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{EpisodeClock, Step, check_continuous, check_state};
    use rand::RngExt;

    /// What a test env gets wrong.
    #[derive(Clone, Copy, PartialEq)]
    enum Bug {
        None,
        /// `reset(Some(seed))` ignores the seed.
        IgnoresSeed,
        /// NaN actions are taken.
        TakesNan,
        /// The time limit is never flagged.
        NoTruncation,
        /// Stepping before reset works.
        NoResetGuard,
    }

    /// x ← x + a + noise on [−10, 10], reward −x², 50 steps.
    struct Walk {
        x: f64,
        rng: Xoshiro256PlusPlus,
        clock: EpisodeClock,
        bug: Bug,
    }

    impl Env for Walk {
        fn name(&self) -> &str {
            "Walk"
        }
        fn observation_space(&self) -> Space {
            Space::symmetric(10.0, 1)
        }
        fn action_space(&self) -> Space {
            Space::symmetric(1.0, 1)
        }
        fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
            if let Some(s) = seed {
                let s = if self.bug == Bug::IgnoresSeed {
                    rand::random()
                } else {
                    s
                };
                self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
            }
            self.x = self.rng.random_range(-1.0..1.0);
            self.clock.reset();
            vec![self.x as f32]
        }
        fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
            if self.bug != Bug::NoResetGuard {
                self.clock.check("Walk")?;
            }
            if self.bug != Bug::TakesNan {
                check_continuous("Walk", action, 1)?;
            }
            let a = action.to_f64()[0];
            self.x = (self.x + a + self.rng.random_range(-0.1..0.1)).clamp(-10.0, 10.0);
            let truncated = self.clock.tick(false) && self.bug != Bug::NoTruncation;
            Ok(Step {
                obs: vec![self.x as f32],
                reward: -self.x * self.x,
                terminated: false,
                truncated,
            })
        }
        fn state(&self) -> Vec<f64> {
            vec![self.x]
        }
        fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
            check_state("Walk", state, 1)?;
            self.x = state[0];
            self.clock.reset();
            Ok(())
        }
        fn max_episode_steps(&self) -> Option<usize> {
            Some(50)
        }
    }

    fn report(bug: Bug) -> ContractReport {
        let make = move || -> Result<Box<dyn Env>, EnvError> {
            Ok(Box::new(Walk {
                x: 0.0,
                rng: Xoshiro256PlusPlus::seed_from_u64(0),
                clock: EpisodeClock::new(Some(50)),
                bug,
            }))
        };
        check_contract(&make, 5).unwrap()
    }

    fn violated(r: &ContractReport) -> Vec<&'static str> {
        r.checks
            .iter()
            .filter(|c| c.failure.is_some())
            .map(|c| c.name)
            .collect()
    }

    #[test]
    fn a_correct_env_passes_and_each_planted_bug_is_named() {
        let ok = report(Bug::None);
        assert!(ok.passed(), "{ok}");
        assert_eq!(ok.checks.len(), 9);
        for (bug, check) in [
            (Bug::IgnoresSeed, "same seed, same episode"),
            (Bug::TakesNan, "invalid actions are errors"),
            (Bug::NoTruncation, "episodes end at the time limit"),
            (Bug::NoResetGuard, "stepping before reset"),
        ] {
            let r = report(bug);
            let v = violated(&r);
            assert!(
                v.iter().any(|name| name.starts_with(check)),
                "{check}: not caught\n{r}"
            );
        }
    }
}
