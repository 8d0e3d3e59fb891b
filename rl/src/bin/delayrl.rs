//! The `delayrl` command line. With no arguments it runs the built-in demo.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use envs::EnvSpec;
use rl::rollout::{FixedPolicy, run_fixed_policy};

#[derive(Parser)]
#[command(
    name = "delayrl",
    version,
    about = "Deep RL with delayed observations and actions, from scratch in Rust"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Train a small MLP on sin(x) with the autograd engine and print the loss (the default).
    Demo {
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..))]
        steps: u64,
    },
    /// List the environments and their options.
    List,
    /// Run a fixed policy and print per-episode return statistics.
    Rollout {
        /// Environment spec, `name:key=value,…` (see `delayrl list`).
        #[arg(long)]
        env: String,
        #[arg(long, value_enum)]
        policy: PolicyArg,
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
        episodes: u64,
        /// Cut each episode after this many steps.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        steps: Option<u64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Replay reference files (Gymnasium's recorded data) and report deviations.
    CheckEnv {
        #[arg(long, value_parser = ["acrobot", "acrobot-nips", "cartpole", "pendulum", "ib"])]
        env: String,
        /// JSONL reference files (single steps, episodes or derivative rows).
        #[arg(long, required = true, num_args = 1..)]
        reference: Vec<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum PolicyArg {
    Zero,
    Random,
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("delayrl: {msg}");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Demo {
        seed: 0,
        steps: 2000,
    }) {
        Command::Demo { seed, steps } => {
            rl::demo::sin_regression(seed, steps as usize, |l| println!("{l}"));
            ExitCode::SUCCESS
        }
        Command::List => {
            println!(
                "environments (options as name:key=value,…; every env also takes the delay options):"
            );
            for info in envs::catalogue() {
                println!("  {:<13} {}", info.name, info.summary);
                for o in info.options {
                    println!("      {:<13} default {:<7} {}", o.key, o.default, o.doc);
                }
            }
            println!("  delay options:");
            for o in envs::registry::delay_options() {
                println!("      {:<13} default {:<7} {}", o.key, o.default, o.doc);
            }
            ExitCode::SUCCESS
        }
        Command::Rollout {
            env,
            policy,
            episodes,
            steps,
            seed,
            json,
        } => {
            let spec = match EnvSpec::parse(&env) {
                Ok(s) => s,
                Err(e) => return fail(e),
            };
            let policy = match policy {
                PolicyArg::Zero => FixedPolicy::Zero,
                PolicyArg::Random => FixedPolicy::Random,
            };
            match run_fixed_policy(
                &spec,
                policy,
                episodes as usize,
                steps.map(|s| s as usize),
                seed,
            ) {
                Ok(stats) if json => {
                    println!(
                        "{}",
                        serde_json::to_string(&stats).expect("stats serialise")
                    );
                    ExitCode::SUCCESS
                }
                Ok(s) => {
                    println!(
                        "{} — {} policy, {} episodes, seed {}",
                        s.env, s.policy, s.episodes, s.seed
                    );
                    println!(
                        "return_mean {:.4}  return_std {:.4}  return_min {:.4}  return_max {:.4}  (mean length {:.1})",
                        s.return_mean, s.return_std, s.return_min, s.return_max, s.length_mean
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e),
            }
        }
        Command::CheckEnv { env, reference } => {
            let mut all_ok = true;
            for path in &reference {
                match envs::check::check_file(&env, path) {
                    Ok(r) => {
                        println!(
                            "{}: {} rows, max |Δstate| {:.3e}, max |Δobs| {:.3e}, max |Δreward| {:.3e} — {}",
                            path.display(),
                            r.rows,
                            r.max_state_dev,
                            r.max_obs_dev,
                            r.max_reward_dev,
                            if r.passed() { "ok" } else { "MISMATCH" }
                        );
                        for f in r.failures.iter().take(10) {
                            println!("    {f}");
                        }
                        if r.failures.len() > 10 {
                            println!("    … and {} more", r.failures.len() - 10);
                        }
                        all_ok &= r.passed();
                    }
                    Err(e) => return fail(e),
                }
            }
            if all_ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
    }
}
