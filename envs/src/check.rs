//! Replays reference files in the shared formats (Gymnasium's recorded data) and reports how
//! far this crate's envs deviate: the engine of `delayrl check-env`.
//!
//! Rows are recognised by their fields: `dsdt` (an Acrobot derivative row), `steps` (a whole
//! episode, replayed closed-loop from `initial_state`), or `state_before` (one step from a set
//! state). Rows carrying `variant` (Acrobot book/nips, CartPole euler/semi-implicit),
//! `action_dtype` (Pendulum float32/float64), `sutton_barto_reward` or `g` are replayed with
//! that setting. Tolerances are the issue's: states 1e-12 for derivatives and single steps,
//! 1e-9 along an episode; observations exact after f32 rounding; rewards, flags, lengths and
//! returns exact.

use serde_json::Value;

use crate::acrobot::{AcrobotVariant, derivatives};
use crate::core::{Action, Env};
use crate::industrial_benchmark::discrete_delta;
use crate::industrial_benchmark::dynamics::{IbState, Ids};
use crate::industrial_benchmark::random::{ReplayIbRandom, Role};
use crate::registry::EnvSpec;

/// Largest state deviation allowed for an Acrobot derivative row or a single step from a set
/// state (absolute, per component).
pub const SINGLE_STEP_TOL: f64 = 1e-12;
/// Largest state deviation allowed at any step of an episode replayed closed-loop (absolute, per
/// component); also the tolerance of every IB state field along an IB replay.
pub const EPISODE_TOL: f64 = 1e-9;

/// What a replay found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CheckReport {
    /// Reference rows replayed (for an IB file: step lines, without the header).
    pub rows: usize,
    /// Largest absolute deviation of any state component over all rows.
    pub max_state_dev: f64,
    /// Largest absolute deviation of any observation component, before f32 rounding.
    pub max_obs_dev: f64,
    /// Largest absolute reward deviation.
    pub max_reward_dev: f64,
    /// Rows whose flags, length, return, observation or tolerance did not match.
    pub failures: Vec<String>,
}

impl CheckReport {
    /// True when no row failed (the deviations are already judged against the tolerances in
    /// `failures`).
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

fn f64s(v: &Value) -> Result<Vec<f64>, String> {
    v.as_array()
        .ok_or("expected an array")?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| "expected a number".to_string()))
        .collect()
}

fn dev(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The env for `name` with the row's settings.
fn env_for(name: &str, row: &Value) -> Result<Box<dyn Env>, String> {
    // a row's own variant wins; `acrobot-nips` only changes the default
    let base = if name == "acrobot-nips" {
        "acrobot"
    } else {
        name
    };
    let mut spec = base.to_string();
    let mut opts = Vec::new();
    match (name, row["variant"].as_str()) {
        ("acrobot" | "acrobot-nips", Some(v)) => opts.push(format!("variant={v}")),
        ("acrobot-nips", None) => opts.push("variant=nips".to_string()),
        ("cartpole", Some("semi-implicit")) => opts.push("integrator=semi-implicit".to_string()),
        _ => {}
    }
    if row["sutton_barto_reward"].as_bool() == Some(true) {
        opts.push("sutton_barto=true".into());
    }
    if let Some(g) = row["g"].as_f64() {
        opts.push(format!("g={g}"));
    }
    if !opts.is_empty() {
        spec = format!("{spec}:{}", opts.join(","));
    }
    EnvSpec::parse(&spec)
        .and_then(|s| s.build_env())
        .map_err(|e| e.to_string())
}

fn action_for(row: &Value, a: &Value) -> Result<Action, String> {
    if let Some(i) = a.as_u64() {
        return Ok(Action::Discrete(i as usize));
    }
    let v = f64s(a)?;
    Ok(match row["action_dtype"].as_str() {
        Some("float32") => Action::F32(v.iter().map(|&x| x as f32).collect()),
        _ => Action::F64(v),
    })
}

/// Compares one step's outputs with a reference record; returns (state, obs, reward) deviations.
fn compare_step(
    env: &dyn Env,
    step: &crate::core::Step,
    rec: &Value,
    what: &str,
    failures: &mut Vec<String>,
) -> Result<(f64, f64, f64), String> {
    let ds = dev(&env.state(), &f64s(&rec["state_after"])?);
    let want_obs: Vec<f64> = f64s(&rec["obs"])?;
    let obs: Vec<f64> = step.obs.iter().map(|&v| v as f64).collect();
    let want32: Vec<f64> = want_obs.iter().map(|&v| v as f32 as f64).collect();
    let dobs = dev(&obs, &want_obs);
    if obs != want32 {
        failures.push(format!("{what}: observation differs after f32 rounding"));
    }
    let dr = (step.reward - rec["reward"].as_f64().ok_or("missing reward")?).abs();
    if dr != 0.0 {
        failures.push(format!(
            "{what}: reward {} vs {}",
            step.reward, rec["reward"]
        ));
    }
    if Some(step.terminated) != rec["terminated"].as_bool() {
        failures.push(format!(
            "{what}: terminated {} vs {}",
            step.terminated, rec["terminated"]
        ));
    }
    if let Some(tr) = rec["truncated"].as_bool()
        && tr != step.truncated
    {
        failures.push(format!("{what}: truncated {} vs {tr}", step.truncated));
    }
    Ok((ds, dobs, dr))
}

/// Replays `rows` of a reference file for env `name` (acrobot, acrobot-nips, cartpole, pendulum).
pub fn check_rows(name: &str, rows: &[Value]) -> Result<CheckReport, String> {
    let mut r = CheckReport {
        rows: rows.len(),
        ..Default::default()
    };
    for (i, row) in rows.iter().enumerate() {
        let id = row["id"]
            .as_str()
            .map(str::to_string)
            .unwrap_or_else(|| format!("row {}", i + 1));
        let mut fail = Vec::new();
        if row.get("dsdt").is_some() {
            if !name.starts_with("acrobot") {
                return Err(format!("{id}: derivative rows exist only for acrobot"));
            }
            let s = f64s(&row["state"])?;
            if s.len() != 4 {
                return Err(format!("{id}: state must have 4 values"));
            }
            let v = if row["variant"].as_str() == Some("nips") || name == "acrobot-nips" {
                AcrobotVariant::Nips
            } else {
                AcrobotVariant::Book
            };
            let d = derivatives(
                [s[0], s[1], s[2], s[3]],
                row["torque"].as_f64().ok_or("missing torque")?,
                v,
            );
            let ds = dev(&d, &f64s(&row["dsdt"])?);
            r.max_state_dev = r.max_state_dev.max(ds);
            if ds > SINGLE_STEP_TOL {
                fail.push(format!("{id}: derivative deviation {ds:e}"));
            }
        } else if let Some(steps) = row["steps"].as_array() {
            let mut env = env_for(name, row)?;
            env.set_state(&f64s(&row["initial_state"])?)
                .map_err(|e| e.to_string())?;
            let mut ret = 0.0;
            for (t, s) in steps.iter().enumerate() {
                let step = env
                    .step(&action_for(row, &s["action"])?)
                    .map_err(|e| format!("{id} step {t}: {e}"))?;
                let (ds, dobs, dr) =
                    compare_step(env.as_ref(), &step, s, &format!("{id} step {t}"), &mut fail)?;
                if ds > EPISODE_TOL {
                    fail.push(format!("{id} step {t}: state deviation {ds:e}"));
                }
                r.max_state_dev = r.max_state_dev.max(ds);
                r.max_obs_dev = r.max_obs_dev.max(dobs);
                r.max_reward_dev = r.max_reward_dev.max(dr);
                ret += step.reward;
            }
            if row["length"].as_u64() != Some(steps.len() as u64) {
                fail.push(format!("{id}: length {} vs {}", steps.len(), row["length"]));
            }
            if row["return"].as_f64() != Some(ret) {
                fail.push(format!("{id}: return {ret} vs {}", row["return"]));
            }
        } else if row.get("state_before").is_some() {
            let mut env = env_for(name, row)?;
            env.set_state(&f64s(&row["state_before"])?)
                .map_err(|e| e.to_string())?;
            let step = env
                .step(&action_for(row, &row["action"])?)
                .map_err(|e| format!("{id}: {e}"))?;
            let (ds, dobs, dr) = compare_step(env.as_ref(), &step, row, &id, &mut fail)?;
            if ds > SINGLE_STEP_TOL {
                fail.push(format!("{id}: state deviation {ds:e}"));
            }
            r.max_state_dev = r.max_state_dev.max(ds);
            r.max_obs_dev = r.max_obs_dev.max(dobs);
            r.max_reward_dev = r.max_reward_dev.max(dr);
        } else {
            return Err(format!(
                "{id}: not a derivative, single-step or episode row"
            ));
        }
        r.failures.extend(fail);
    }
    Ok(r)
}

/// The logged draws of an IB record (`[role, value, …]`), without IBGym's reseeding draw.
fn ib_draws(v: &Value) -> Result<Vec<(Role, f64)>, String> {
    let mut out = Vec::new();
    for d in v.as_array().ok_or("draws must be an array")? {
        let role = d[0].as_str().ok_or("a draw needs a role")?;
        if role == "wrapper_seed" {
            continue;
        }
        let r = Role::from_name(role).ok_or_else(|| format!("unknown draw role `{role}`"))?;
        out.push((r, d[1].as_f64().ok_or("a draw needs a value")?));
    }
    Ok(out)
}

/// The IB's state fields as the reference names them, with our values.
fn ib_fields(s: &IbState) -> Vec<(String, f64)> {
    let mut v: Vec<(String, f64)> = [
        ("p", s.p),
        ("v", s.v),
        ("g", s.g),
        ("h", s.h),
        ("hv", s.hv),
        ("hg", s.hg),
        ("he", s.he),
        ("ve", s.ve),
        ("ge", s.ge),
        ("fb", s.fb),
        ("f", s.f),
        ("coc", s.coc),
        ("oc", s.oc),
        ("MC", s.mc),
        ("c", s.c),
        ("cost", s.cost),
        ("reward", s.reward),
        ("gs_domain", s.gs.domain as f64),
        ("gs_sys_response", s.gs.response as f64),
        ("gs_phi_idx", s.gs.phi as f64),
        ("seq_step", s.seq_step as f64),
        ("seq_len", s.seq_len as f64),
        ("seq_rate", s.seq_rate),
    ]
    .iter()
    .map(|(k, x)| (k.to_string(), *x))
    .collect();
    v.extend(s.o.iter().enumerate().map(|(i, &x)| (format!("o[{i}]"), x)));
    v
}

fn ib_state_dev(s: &IbState, r: &Value) -> Result<(f64, String), String> {
    let mut worst = (0.0, String::new());
    for (k, ours) in ib_fields(s) {
        let want = match k.strip_prefix("o[") {
            Some(i) => r["o"][i.trim_end_matches(']').parse::<usize>().unwrap()].as_f64(),
            None => r[k.as_str()].as_f64(),
        }
        .ok_or_else(|| format!("state field `{k}` missing"))?;
        let d = (ours - want).abs();
        if d.is_nan() || d > worst.0 {
            worst = (if d.is_nan() { f64::INFINITY } else { d }, k);
        }
    }
    Ok(worst)
}

/// Replays one IB episode file (a header line, then step lines) from its logged draws.
pub fn check_ib(rows: &[Value]) -> Result<CheckReport, String> {
    let h = rows
        .first()
        .filter(|h| h["type"].as_str() == Some("header"))
        .ok_or("an IB file starts with a header line")?;
    let id = h["id"].as_str().unwrap_or("episode").to_string();
    let mut r = CheckReport {
        rows: rows.len() - 1,
        ..Default::default()
    };
    let mut draws = ib_draws(&h["ctor_sequence_draws"])?;
    draws.extend(ib_draws(&h["ctor_step_draws"])?);
    let mut rng = ReplayIbRandom::new(draws);
    let stationary = h["stationary_setpoint"].as_bool().unwrap_or(true);
    let setpoint = h["setpoint"].as_f64().ok_or("header needs a setpoint")?;
    let mut ids = Ids::new(setpoint, stationary, &mut rng);
    let (d, field) = ib_state_dev(&ids.state, &h["initial_state"])?;
    r.max_state_dev = d;
    if d > EPISODE_TOL {
        r.failures
            .push(format!("{id}: construction differs in {field} by {d:e}"));
    }
    let discrete = h["action_type"].as_str() == Some("discrete");
    for (t, step) in rows[1..].iter().enumerate() {
        rng.extend(ib_draws(&step["draws"])?);
        let delta = if discrete {
            discrete_delta(
                step["action"]
                    .as_u64()
                    .ok_or("a discrete action is an index")? as usize,
            )
        } else {
            let a = f64s(&step["action"])?;
            if a.len() != 3 {
                return Err(format!("{id} step {t}: a continuous action has 3 values"));
            }
            [a[0], a[1], a[2]]
        };
        // a replay whose dynamics ask for a draw the log does not have next has diverged
        let stepped =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| ids.step(delta, &mut rng)));
        if let Err(e) = stepped {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_else(|| "replay diverged".into());
            r.failures.push(format!("{id} step {t}: {msg}"));
            return Ok(r);
        }
        if rng.remaining() != 0 {
            r.failures.push(format!(
                "{id} step {t}: {} logged draws were not used",
                rng.remaining()
            ));
        }
        let (d, field) = ib_state_dev(&ids.state, &step["state"])?;
        r.max_state_dev = r.max_state_dev.max(d);
        if d > EPISODE_TOL {
            r.failures
                .push(format!("{id} step {t}: {field} differs by {d:e}"));
        }
        if let Some(obs) = step.get("obs") {
            let s = &ids.state;
            r.max_obs_dev = r
                .max_obs_dev
                .max(dev(&[s.p, s.v, s.g, s.h, s.f, s.c], &f64s(obs)?));
        }
        let dr = (ids.state.reward - step["reward"].as_f64().ok_or("missing reward")?).abs();
        r.max_reward_dev = r.max_reward_dev.max(dr);
        if dr != 0.0 {
            r.failures
                .push(format!("{id} step {t}: reward differs by {dr:e}"));
        }
    }
    Ok(r)
}

/// Reads a JSONL reference file and replays it.
pub fn check_file(name: &str, path: &std::path::Path) -> Result<CheckReport, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let rows: Vec<Value> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| format!("{}:{}: {e}", path.display(), i + 1))
        })
        .collect::<Result<_, _>>()?;
    if name == "ib" {
        return check_ib(&rows);
    }
    check_rows(name, &rows)
}

/// One part of a walker-fixture replay.
#[derive(Clone, Debug, PartialEq)]
pub struct SectionCheck {
    /// Human-readable name of the part, e.g. `free flight, euler: 200 simulation steps`.
    pub section: String,
    /// Values or steps compared.
    pub items: usize,
    /// Largest deviation, max |ours − MuJoCo| / max(1, |MuJoCo|).
    pub max_dev: f64,
    /// The largest `max_dev` this section may have (walkers.md's tolerance for its kind).
    pub tolerance: f64,
}

impl SectionCheck {
    /// True when `max_dev` is within `tolerance`.
    pub fn passed(&self) -> bool {
        self.max_dev <= self.tolerance
    }
}

fn relative_dev(ours: &[f64], theirs: &[f64]) -> f64 {
    if ours.len() != theirs.len() {
        return f64::INFINITY;
    }
    ours.iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0, f64::max)
}

/// The fixtures' control law: zero, or u_j = 0.5·sin(0.1·k·(j + 1) + j) at control step k.
fn fixture_ctrl(sinusoidal: bool, k: usize, nu: usize) -> Vec<f64> {
    (0..nu)
        .map(|j| {
            if sinusoidal {
                0.5 * (0.1 * k as f64 * (j as f64 + 1.0) + j as f64).sin()
            } else {
                0.0
            }
        })
        .collect()
}

/// Replays MuJoCo's walker fixtures (`walkers/mujoco-dynamics-fixtures.json`, or the parts of
/// it copied into `envs/tests/data/walkers/`) for `env` (`hopper`, `walker2d`, `halfcheetah`):
/// every section the file has, with walkers.md's tolerances — kinematics, mass matrix, forces
/// and energies at the random states (1e-10); contact-free trajectories with Euler and RK4
/// (1e-9); one control step with contacts from MuJoCo's own state (1e-7); free-running contact
/// rollouts for 100 control steps (1e-6; Hopper's sinusoidal one folds onto itself, which the
/// simulator does not model, and is left out).
pub fn check_walker_fixtures(env: &str, file: &Value) -> Result<Vec<SectionCheck>, String> {
    use crate::planar::{Integrator, robots};
    let (key, model) = match env {
        "hopper" => ("hopper", robots::hopper()),
        "walker2d" => ("walker2d", robots::walker2d()),
        "halfcheetah" => ("half_cheetah", robots::half_cheetah()),
        _ => return Err(format!("no walker fixtures for `{env}`")),
    };
    let entry = &file["models"][key];
    if entry.is_null() {
        return Err(format!(
            "the file has no `models.{key}` entry (is it a walker fixture file?)"
        ));
    }
    // the full fixture file nests each section under its name; the copies hold one section
    let section = |name: &str, marker: &str| -> Option<&Value> {
        if !entry[name].is_null() {
            Some(&entry[name])
        } else if !entry[marker].is_null() {
            Some(entry)
        } else {
            None
        }
    };
    let num = |v: &Value| f64s(v);
    let flat = |v: &Value| -> Result<Vec<f64>, String> {
        let mut out = Vec::new();
        for row in v.as_array().ok_or("expected an array")? {
            out.extend(f64s(row)?);
        }
        Ok(out)
    };
    let mut report = Vec::new();
    if let Some(states) = entry["random_states"].as_array() {
        let (mut items, mut worst) = (0, 0.0f64);
        for s in states {
            let (q, v, u) = (num(&s["qpos"])?, num(&s["qvel"])?, num(&s["ctrl"])?);
            let kin = model.kinematics(&q);
            let (kinetic, potential) = model.energies(&q, &v);
            let pairs = [
                (kin.com.concat(), flat(&s["body_com_xz"])?),
                (model.mass_matrix(&q), flat(&s["mass_matrix"])?),
                (model.bias(&q, &v), num(&s["qfrc_bias"])?),
                (model.passive(&q, &v), num(&s["qfrc_passive"])?),
                (model.actuator_force(&u), num(&s["qfrc_actuator"])?),
                (
                    model.unconstrained_acceleration(&q, &v, &u),
                    num(&s["qacc_unconstrained"])?,
                ),
                (
                    vec![kinetic, potential],
                    vec![
                        s["kinetic_energy"].as_f64().ok_or("kinetic_energy")?,
                        s["potential_energy"].as_f64().ok_or("potential_energy")?,
                    ],
                ),
            ];
            for (ours, theirs) in pairs {
                items += theirs.len();
                worst = worst.max(relative_dev(&ours, &theirs));
            }
        }
        report.push(SectionCheck {
            section: format!(
                "random states ({}): COM, M, forces, q̈, energies",
                states.len()
            ),
            items,
            max_dev: worst,
            tolerance: 1e-10,
        });
    }
    if let Some(ff) = section("free_flight", "euler") {
        for (name, integrator) in [("euler", Integrator::Euler), ("rk4", Integrator::Rk4)] {
            let (mut q, mut v) = (num(&ff["initial_qpos"])?, num(&ff["initial_qvel"])?);
            let qs = ff[name]["qpos_after_each_sim_step"]
                .as_array()
                .ok_or("free_flight qpos")?;
            let vs = ff[name]["qvel_after_each_sim_step"]
                .as_array()
                .ok_or("free_flight qvel")?;
            let mut worst = 0.0f64;
            for (step, (theirs_q, theirs_v)) in qs.iter().zip(vs).enumerate() {
                let ctrl = fixture_ctrl(true, step / model.frame_skip, model.nu());
                model.step_free(&mut q, &mut v, &ctrl, integrator);
                worst = worst
                    .max(relative_dev(&q, &num(theirs_q)?))
                    .max(relative_dev(&v, &num(theirs_v)?));
            }
            report.push(SectionCheck {
                section: format!("free flight, {name}: {} simulation steps", qs.len()),
                items: qs.len(),
                max_dev: worst,
                tolerance: 1e-9,
            });
        }
    }
    if let Some(rollouts) = section("contact_rollouts", "zero") {
        let inv = model.inverse_weights();
        let (q0, v0) = (
            num(&rollouts["initial_qpos"])?,
            num(&rollouts["initial_qvel"])?,
        );
        for kind in ["zero", "sin"] {
            let r = &rollouts[kind];
            let qs = r["qpos_after_each_control_step"]
                .as_array()
                .ok_or("rollout qpos")?;
            let vs = r["qvel_after_each_control_step"]
                .as_array()
                .ok_or("rollout qvel")?;
            let self_contact = r["self_contact_during_control_step"].as_array();
            let touching = |k: usize| {
                self_contact.and_then(|s| s.get(k)).and_then(Value::as_bool) == Some(true)
            };
            let (mut checked, mut worst) = (0, 0.0f64);
            for k in 0..qs.len() {
                if touching(k) {
                    continue;
                }
                let (mut q, mut v) = if k == 0 {
                    (q0.clone(), v0.clone())
                } else {
                    (num(&qs[k - 1])?, num(&vs[k - 1])?)
                };
                model.control_step(
                    &mut q,
                    &mut v,
                    &fixture_ctrl(kind == "sin", k, model.nu()),
                    &inv,
                );
                worst = worst
                    .max(relative_dev(&q, &num(&qs[k])?))
                    .max(relative_dev(&v, &num(&vs[k])?));
                checked += 1;
            }
            report.push(SectionCheck {
                section: format!("contacts, {kind} control: one control step from MuJoCo's state ({checked} steps without self-contact)"),
                items: checked,
                max_dev: worst,
                tolerance: 1e-7,
            });
            if key == "hopper" && kind == "sin" {
                continue;
            }
            let (mut q, mut v) = (q0.clone(), v0.clone());
            let mut worst = 0.0f64;
            let steps = qs.len().min(100);
            for (k, theirs) in qs.iter().take(steps).enumerate() {
                model.control_step(
                    &mut q,
                    &mut v,
                    &fixture_ctrl(kind == "sin", k, model.nu()),
                    &inv,
                );
                worst = worst.max(relative_dev(&q, &num(theirs)?));
            }
            report.push(SectionCheck {
                section: format!("contacts, {kind} control: free-running, {steps} control steps"),
                items: steps,
                max_dev: worst,
                tolerance: 1e-6,
            });
        }
    }
    if report.is_empty() {
        return Err(format!(
            "models.{key} has none of random_states, free_flight, contact_rollouts"
        ));
    }
    Ok(report)
}

/// Reads a walker fixture file (JSON) and replays it.
pub fn check_walker_file(env: &str, path: &std::path::Path) -> Result<Vec<SectionCheck>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let file: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    check_walker_fixtures(env, &file).map_err(|e| format!("{}: {e}", path.display()))
}
