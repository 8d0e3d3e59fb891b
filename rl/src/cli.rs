//! The `delayrl` command line, as a library function so that a program of one's own can run
//! it with algorithms it registered itself ([`crate::registry::register`]; the
//! `new_algorithm` example). With no arguments it runs the default job,
//! `reproduce delayed-pendulum`.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// `println!` that ends the program quietly when stdout is closed (`delayrl list | head`).
macro_rules! println {
    ($($arg:tt)*) => {{
        let mut out = std::io::stdout().lock();
        if writeln!(out, $($arg)*).is_err() {
            std::process::exit(0);
        }
    }};
}

use crate::RlError;
use crate::rollout::{FixedPolicy, run_fixed_policy};
use crate::run::{OutMode, Progress, RunConfig};
use clap::{Parser, Subcommand, ValueEnum};
use envs::EnvSpec;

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
    /// Train an agent; writes config.toml, metrics.jsonl, curve.csv, curve.svg, checkpoint/
    /// and summary.json into --out.
    Train(TrainArgs),
    /// Rerun a published table (a grid of training runs) and print it beside the paper's;
    /// writes table.md, table.json, report.html and every cell's run folder into --out.
    Reproduce {
        /// delayed-pendulum | adrl-toy | adrl-acrobot | adrl-mujoco | vdpo-mujoco | vdpo-steps |
        /// dfbt-deterministic | dfbt-stochastic | belief-models | ib-thesis (--table, --protocol) | …
        /// (an unknown name is an error that lists them all)
        experiment: String,
        /// The minutes-long version (smaller budgets and grids; the table's header says so).
        #[arg(long)]
        quick: bool,
        /// Seeds per cell group (default: the reproduction's).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        seeds: Option<u64>,
        /// ib-thesis: which thesis table, 4.1 … 4.21, all, or protocol (the protocol study);
        /// default 4.21.
        #[arg(long)]
        table: Option<String>,
        /// ib-thesis: thesis (what its code does: time limit terminal, its target cadence, seed
        /// 123) or corrected (the default: truncation bootstrapped, 5 seeds).
        #[arg(long)]
        protocol: Option<String>,
        /// Output folder (default delayrl-runs/NAME or delayrl-runs/NAME-quick).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Cells run in parallel (default: the machine's cores).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        jobs: Option<u64>,
        /// Run only the cells whose index ≡ i (mod n), e.g. 0/4 (Slurm arrays).
        #[arg(long, conflicts_with = "cell")]
        shard: Option<String>,
        /// Run only this cell (Ray tasks; see --list-cells).
        #[arg(long)]
        cell: Option<String>,
        /// Run only the cells of this phase (a pipeline's step: datasets, beliefs, …; Slurm
        /// passes; see --list-cells).
        #[arg(long, conflicts_with = "cell")]
        phase: Option<u8>,
        /// Print the cells as JSON lines and exit.
        #[arg(long)]
        list_cells: bool,
        /// Replace the contents of --out.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        quiet: bool,
        /// Every training cell also writes TensorBoard event files into its run folder
        /// (`tensorboard --logdir OUT/cells` overlays them).
        #[arg(long)]
        tensorboard: bool,
    },
    /// Build a reproduction's table from the folders of its shards (`reproduce --shard`).
    Merge {
        /// The shards' output folders.
        #[arg(required = true, num_args = 1..)]
        dirs: Vec<PathBuf>,
        /// Where table.md, table.json and report.html go.
        #[arg(long)]
        out: PathBuf,
    },
    /// Offline datasets in D4RL's layout (.safetensors): record one, or describe one.
    Dataset {
        #[command(subcommand)]
        action: DatasetCommand,
    },
    /// Belief models of the unseen states (DFBT's direct transformer, D-SAC's recursive
    /// model), trained offline on a dataset.
    Belief {
        #[command(subcommand)]
        action: BeliefCommand,
    },
    /// Train a small MLP on sin(x) with the autograd engine and print the loss.
    Demo {
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..))]
        steps: u64,
    },
    /// List the algorithms, the environments and their options.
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
    /// Draw one episode as an SVG: a strip of frames, or an animation with --animate.
    Render {
        /// Environment spec (default: the checkpoint's run env).
        #[arg(long, required_unless_present = "checkpoint")]
        env: Option<String>,
        /// A run folder of `delayrl train` (or its checkpoint/): its agent acts, greedily.
        #[arg(long, conflicts_with = "policy")]
        checkpoint: Option<PathBuf>,
        /// Without --checkpoint: who acts.
        #[arg(long, value_enum)]
        policy: Option<PolicyArg>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Cut the episode after this many steps.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        steps: Option<u64>,
        /// Frames in the strip.
        #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u64).range(1..=60))]
        frames: u64,
        /// Every step, animated (opens and plays in a web browser).
        #[arg(long)]
        animate: bool,
        /// The SVG file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Check an env: without --reference, the Gymnasium-shaped contract every env keeps
    /// (seeding, spaces, time limits, invalid actions, set_state; `envs::contract`) on the
    /// env of any spec; with --reference, replay reference files (Gymnasium's recorded data)
    /// and report deviations.
    CheckEnv {
        /// An env spec (`delayrl list`); with --reference one of acrobot, acrobot-nips,
        /// cartpole, pendulum, ib, hopper, walker2d, halfcheetah.
        #[arg(long)]
        env: String,
        /// Reference files: JSONL (single steps, episodes or derivative rows), or for the
        /// walkers MuJoCo's fixture JSON (walkers/mujoco-dynamics-fixtures.json or its parts).
        #[arg(long, num_args = 1..)]
        reference: Vec<PathBuf>,
    },
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Algorithm (see `delayrl list`).
    #[arg(long)]
    algo: Option<String>,
    /// Environment spec, `name:key=value,…` (see `delayrl list`).
    #[arg(long)]
    env: Option<String>,
    /// Observation delay in steps (sets the env's `delay` option).
    #[arg(long)]
    delay: Option<usize>,
    /// Train the algorithm's ensemble version instead: `sunrise` turns --algo sac, a-sac,
    /// bpql into sunrise-sac, sunrise-a-sac, sunrise-bpql (its settings: [agent.ensemble]).
    #[arg(long)]
    ensemble: Option<String>,
    /// Total environment steps (offline algorithms: gradient steps).
    #[arg(long)]
    steps: Option<u64>,
    #[arg(long)]
    seed: Option<u64>,
    /// Offline algorithms (bc, cql, iql, their aug-/belief- versions, dtcorl): the dataset
    /// to learn from (`delayrl dataset make`); sets `trainer.dataset`.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Belief-based learners (belief-*, dtcorl, dfbt-sac, d-sac): the belief model file
    /// (`delayrl belief train`); sets `agent.belief`.
    #[arg(long)]
    belief: Option<PathBuf>,
    /// TOML file with `algo`, `env`, `[trainer]` and `[agent]` settings (over the presets;
    /// flags win over the file). A run's own config.toml is such a file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run saved in --out (its config.toml; --steps may extend it).
    #[arg(long, conflicts_with = "force")]
    resume: bool,
    /// Replace the contents of a non-empty --out.
    #[arg(long)]
    force: bool,
    /// No progress bar or per-evaluation lines.
    #[arg(long)]
    quiet: bool,
    /// Also write the logged scalars as TensorBoard event files into --out/tensorboard/
    /// (sets `[log] tensorboard = true`, kept in config.toml; with --resume, turns it on).
    #[arg(long)]
    tensorboard: bool,
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Record a dataset with D4RL's recipe (docs/datasets.md): random (uniform policy),
    /// medium / expert (a run's policy with its own noise), medium-replay (a run's replay),
    /// medium-expert (two files concatenated), mixed (any files concatenated).
    Make {
        #[arg(long, value_enum)]
        kind: KindArg,
        /// Environment spec, delay-free (random: required; otherwise the run's env).
        #[arg(long)]
        env: Option<String>,
        /// A `delayrl train` run folder (medium, expert, medium-replay).
        #[arg(long)]
        run: Option<PathBuf>,
        /// The expert run whose final evaluation is recorded as the expert return (an
        /// expert dataset's own --run by default).
        #[arg(long)]
        expert_run: Option<PathBuf>,
        /// medium-expert: the medium file, then the expert file; mixed: every file, in order.
        #[arg(long)]
        from: Vec<PathBuf>,
        /// Transitions to record (random, medium, expert).
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..))]
        steps: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The .safetensors file to write.
        #[arg(long)]
        out: PathBuf,
        /// Replace --out if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Print a dataset's shape, episodes, return statistics and recorded references.
    Info {
        file: PathBuf,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BeliefCommand {
    /// Train a belief on a dataset's windows and save it (.safetensors); prints the
    /// held-out forecast error beside zero-order hold and constant velocity.
    Train {
        /// A dataset file (`delayrl dataset make`).
        #[arg(long)]
        dataset: PathBuf,
        /// transformer (DFBT) | recursive (D-SAC) | gru (DT-CORL's GRU baseline).
        #[arg(long, value_parser = ["transformer", "recursive", "gru"])]
        kind: Option<String>,
        /// Δ: the longest forecast.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
        delay: Option<u64>,
        /// Gradient steps.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        steps: Option<u64>,
        /// TOML with [belief] (shape) and [train] (optimiser, steps) settings; flags win.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The .safetensors model file to write.
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum KindArg {
    Random,
    Medium,
    MediumReplay,
    Expert,
    MediumExpert,
    Mixed,
}

/// `dataset make`: check, record, then write atomically.
fn dataset_make(
    args: crate::dataset::MakeArgs,
    out: &std::path::Path,
    force: bool,
) -> Result<String, RlError> {
    if out.exists() && !force {
        return Err(RlError::config(format!(
            "--out {}: exists (use --force to replace it)",
            out.display()
        )));
    }
    if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(RlError::config(format!(
            "--out {}: a dataset file is named *.safetensors",
            out.display()
        )));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        return Err(RlError::config(format!(
            "--out {}: folder {} does not exist",
            out.display(),
            dir.display()
        )));
    }
    let data = crate::dataset::make(&args)?;
    data.save(out)?;
    Ok(dataset_text(&data, &out.display().to_string()))
}

fn dataset_text(d: &crate::dataset::Dataset, name: &str) -> String {
    let r = d.returns();
    let terminals = d.terminals.iter().filter(|&&t| t).count();
    let timeouts = d.timeouts.iter().filter(|&&t| t).count();
    let mut s = format!(
        "{name}: {} dataset of {} ({})\n  {} transitions, |S| = {}, |A| = {}; {} episodes ({terminals} terminal, {timeouts} timeouts)\n  episode return {:.1} ± {:.1} (min {:.1}, max {:.1}), mean length {:.1}",
        d.info.kind,
        d.info.env,
        d.info.source,
        d.len(),
        d.obs_dim,
        d.act_dim,
        r.episodes,
        r.mean,
        r.std,
        r.min,
        r.max,
        r.mean_length
    );
    match (d.info.random_return, d.info.expert_return) {
        (Some(lo), Some(hi)) => {
            s += &format!(
                "\n  references: random {lo:.1}, expert {hi:.1}; the data's normalised score {:.1}",
                d.normalised_score(r.mean).unwrap_or(f64::NAN)
            )
        }
        (Some(lo), None) => {
            s += &format!("\n  references: random {lo:.1}, no expert return recorded")
        }
        _ => s += "\n  no reference returns recorded",
    }
    s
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

/// The run config `train` asks for; nothing is written here.
fn resolve_train(a: &TrainArgs) -> Result<(RunConfig, OutMode), RlError> {
    if a.resume {
        if a.algo.is_some()
            || a.env.is_some()
            || a.delay.is_some()
            || a.ensemble.is_some()
            || a.seed.is_some()
            || a.config.is_some()
        {
            return Err(RlError::config(
                "--resume continues with the run's own config.toml; only --steps (to extend it) and --tensorboard may be given",
            ));
        }
        let mut cfg = crate::run::saved_config(&a.out)?;
        cfg.log.tensorboard |= a.tensorboard;
        if let Some(steps) = a.steps {
            cfg.set_total_steps(steps);
            cfg.resolve()?;
        }
        return Ok((cfg, OutMode::Resume));
    }
    let mut cfg = match &a.config {
        Some(path) => RunConfig::from_file(path, a.algo.as_deref(), a.env.as_deref())?,
        None => {
            let (Some(algo), Some(env)) = (&a.algo, &a.env) else {
                return Err(RlError::config(
                    "train needs --algo and --env (or a --config file naming them)",
                ));
            };
            RunConfig::preset(algo, env)?
        }
    };
    if let Some(kind) = &a.ensemble {
        // the ensemble version of the algorithm named, from its presets (and the file's)
        let lifted = crate::registry::ensemble_of(kind, &cfg.algo)?.name;
        cfg = match &a.config {
            Some(path) => RunConfig::from_file(path, Some(lifted), a.env.as_deref())?,
            None => RunConfig::preset(lifted, &cfg.env)?,
        };
    }
    if let Some(d) = a.delay {
        cfg.set_delay(d);
    }
    if let Some(s) = a.steps {
        cfg.set_total_steps(s);
    }
    if let Some(s) = a.seed {
        cfg.set_seed(s);
    }
    cfg.log.tensorboard |= a.tensorboard;
    if let Some(path) = &a.dataset {
        if !cfg.trainer.contains_key("dataset") {
            return Err(RlError::config(format!(
                "--dataset: {} learns online, from its env (the offline algorithms: {})",
                cfg.algo,
                crate::registry::offline_algorithms().join(", ")
            )));
        }
        cfg.set_trainer("dataset", path.display().to_string());
    }
    if let Some(path) = &a.belief {
        if !cfg.agent.contains_key("belief") {
            return Err(RlError::config(format!(
                "--belief: {} reads no belief model",
                cfg.algo
            )));
        }
        cfg.set_agent("belief", path.display().to_string());
    }
    cfg.resolve()?;
    Ok((
        cfg,
        if a.force {
            OutMode::Force
        } else {
            OutMode::Fresh
        },
    ))
}

fn train(a: &TrainArgs) -> ExitCode {
    let (cfg, mode) = match resolve_train(a) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let progress = if a.quiet {
        Progress::Quiet
    } else {
        Progress::Bar
    };
    match crate::run::execute(&cfg, &a.out, mode, progress) {
        Ok(s) => {
            print_summary(&s, &a.out);
            ExitCode::SUCCESS
        }
        // bad input (flags, config, env, a checkpoint that cannot be used): exit 2
        Err(
            e @ (RlError::Config(_)
            | RlError::Env(_)
            | RlError::Checkpoint { .. }
            | RlError::Nn(
                nn::NnError::Corrupt { .. }
                | nn::NnError::Format { .. }
                | nn::NnError::Mismatch { .. },
            )),
        ) => fail(e),
        Err(e) => {
            eprintln!("delayrl: {e}");
            ExitCode::from(1)
        }
    }
}

fn print_summary(s: &crate::run::Summary, out: &std::path::Path) {
    println!(
        "{} on {} (seed {}): final evaluation {:.1} ± {:.1} (median {:.1}), best {:.1} at step {}; {} steps in {:.1} s ({:.0} steps/s)",
        s.algo,
        s.env,
        s.seed,
        s.final_eval_mean,
        s.final_eval_std,
        s.final_eval_median,
        s.best_eval_mean,
        s.best_eval_step,
        s.steps,
        s.wall_seconds,
        s.steps_per_second
    );
    if let Ok(text) = std::fs::read_to_string(out.join("curve.csv")) {
        print!("{}", crate::run::text_curve(&text));
    }
    println!(
        "learning curve: {}   logs: {}   summary: {}",
        out.join("curve.svg").display(),
        out.join("metrics.jsonl").display(),
        out.join("summary.json").display()
    );
}

/// The default job: `reproduce delayed-pendulum` — delay-free SAC, and A-SAC, BPQL and AD-SAC
/// at Δ = 10 on Pendulum, in parallel — into `delayrl-runs/default` (replaced on every run: it
/// is the default job's own folder).
fn default_job() -> ExitCode {
    let out = PathBuf::from("delayrl-runs/default");
    println!(
        "delayrl: no command given, running the default job (`delayrl reproduce delayed-pendulum`, about 3 minutes on 2 cores):\n\
         SAC learns Pendulum-v1 without delay, then A-SAC, BPQL and AD-SAC learn it with a 10-step observation delay.\n\
         A random policy scores about -1,230 per episode, a good one about -150. `delayrl --help` shows the rest."
    );
    let r = match crate::reproduce::reproduction("delayed-pendulum") {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let req = crate::reproduce::GridRun {
        options: crate::reproduce::GridOptions::default(),
        out: out.clone(),
        jobs: std::thread::available_parallelism().map_or(1, |n| n.get()),
        shard: None,
        cell: None,
        phase: None,
        force: true,
        progress: Progress::Bar,
        tensorboard: false,
    };
    match crate::reproduce::run(r, &req) {
        Ok(res) => {
            if let Some(t) = res.table {
                println!("{}", t.markdown());
            }
            println!(
                "learning curves: {}   report: {}   runs: {}",
                out.join("curves-0.svg").display(),
                out.join("report.html").display(),
                out.join("cells").display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

/// A one-process reproduction's outcome: its table printed and where it is, or the error
/// (bad input: one line, exit code 2).
fn table_written(result: Result<String, RlError>, out: &std::path::Path) -> ExitCode {
    match result {
        Ok(table) => {
            println!("{table}");
            println!("written to {}", out.join("table.md").display());
            ExitCode::SUCCESS
        }
        Err(e @ (RlError::Config(_) | RlError::Env(_))) => fail(e),
        Err(e) => {
            eprintln!("delayrl: {e}");
            ExitCode::from(1)
        }
    }
}

/// Runs the command line on the process's arguments (what the `delayrl` binary does).
pub fn main() -> ExitCode {
    run(std::env::args_os())
}

/// Runs the command line on `args` (the first is the program name, as in `std::env::args`),
/// with every algorithm registered so far: a usage error prints clap's message and returns
/// exit code 2, a bad value or a failed run one line and 2 or 1.
pub fn run<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version are "errors" that print to stdout and exit 0
            let _ = e.print();
            return ExitCode::from(e.exit_code().clamp(0, 255) as u8);
        }
    };
    let Some(command) = cli.command else {
        return default_job();
    };
    match command {
        Command::Train(args) => train(&args),
        Command::Reproduce {
            experiment,
            quick,
            seeds,
            table,
            protocol,
            out,
            jobs,
            shard,
            cell,
            phase,
            list_cells,
            force,
            quiet,
            tensorboard,
        } => {
            let progress = if quiet {
                Progress::Quiet
            } else {
                Progress::Bar
            };
            let default_out = || {
                PathBuf::from(format!(
                    "delayrl-runs/{experiment}{}",
                    if quick { "-quick" } else { "" }
                ))
            };
            if tensorboard && experiment == "belief-models" {
                return fail(format!(
                    "--tensorboard is for the grid reproductions ({experiment} runs outside the grid)"
                ));
            }
            if experiment == "belief-models" {
                if table.is_some()
                    || protocol.is_some()
                    || seeds.is_some()
                    || shard.is_some()
                    || cell.is_some()
                {
                    return fail(
                        "belief-models measures inference times in one process: it takes --quick, --out and --force only",
                    );
                }
                let mode = if force {
                    OutMode::Force
                } else {
                    OutMode::Fresh
                };
                let out = out.unwrap_or_else(default_out);
                return table_written(crate::reproduce::belief_models(&out, quick, mode), &out);
            }
            let r = match crate::reproduce::reproduction(&experiment) {
                Ok(r) => r,
                Err(e) => return fail(e),
            };
            let options = crate::reproduce::GridOptions {
                quick,
                seeds: seeds.map(|s| s as usize),
                table,
                protocol,
            };
            if list_cells {
                return match crate::reproduce::list_cells(r, &options) {
                    Ok(lines) => {
                        for l in lines {
                            println!("{l}");
                        }
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(e),
                };
            }
            let shard = match shard
                .as_deref()
                .map(crate::reproduce::Shard::parse)
                .transpose()
            {
                Ok(s) => s,
                Err(e) => return fail(e),
            };
            let jobs = jobs
                .map(|j| j as usize)
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let req = crate::reproduce::GridRun {
                options,
                out: out.unwrap_or_else(default_out),
                jobs,
                shard,
                cell,
                phase,
                force,
                progress,
                tensorboard,
            };
            match crate::reproduce::run(r, &req) {
                Ok(res) => {
                    match &res.table {
                        Some(t) => {
                            println!("{}", t.markdown());
                            println!(
                                "written to {} (report: {}); {} cells run here in {:.2} core-hours",
                                req.out.join("table.md").display(),
                                req.out.join("report.html").display(),
                                res.cells_run,
                                res.wall_seconds / 3600.0
                            );
                        }
                        None => println!(
                            "{} cells done in {} ({:.2} core-hours); `delayrl merge` builds the table once every shard is done",
                            res.cells_run,
                            req.out.display(),
                            res.wall_seconds / 3600.0
                        ),
                    }
                    ExitCode::SUCCESS
                }
                Err(e @ (RlError::Config(_) | RlError::Env(_) | RlError::Checkpoint { .. })) => {
                    fail(e)
                }
                Err(e) => {
                    eprintln!("delayrl: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::Merge { dirs, out } => match crate::reproduce::merge(&dirs, &out) {
            Ok(t) => {
                println!("{}", t.markdown());
                println!("written to {}", out.join("table.md").display());
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Demo { seed, steps } => {
            crate::demo::sin_regression(seed, steps as usize, |l| println!("{l}"));
            ExitCode::SUCCESS
        }
        Command::Dataset { action } => match action {
            DatasetCommand::Make {
                kind,
                env,
                run,
                expert_run,
                from,
                steps,
                seed,
                out,
                force,
            } => {
                let kind = match kind {
                    KindArg::Random => crate::dataset::Kind::Random,
                    KindArg::Medium => crate::dataset::Kind::Medium,
                    KindArg::MediumReplay => crate::dataset::Kind::MediumReplay,
                    KindArg::Expert => crate::dataset::Kind::Expert,
                    KindArg::MediumExpert => crate::dataset::Kind::MediumExpert,
                    KindArg::Mixed => crate::dataset::Kind::Mixed,
                };
                let args = crate::dataset::MakeArgs {
                    kind,
                    env,
                    run,
                    expert_run,
                    from,
                    steps: steps as usize,
                    seed,
                };
                match dataset_make(args, &out, force) {
                    Ok(text) => {
                        println!("{text}");
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(e),
                }
            }
            DatasetCommand::Info { file, json } => match crate::dataset::Dataset::load(&file) {
                Ok(d) if json => {
                    let v = serde_json::json!({
                        "file": file.display().to_string(),
                        "info": d.info,
                        "transitions": d.len(),
                        "obs_dim": d.obs_dim,
                        "act_dim": d.act_dim,
                        "terminals": d.terminals.iter().filter(|&&t| t).count(),
                        "timeouts": d.timeouts.iter().filter(|&&t| t).count(),
                        "returns": d.returns(),
                        "normalised_score": d.normalised_score(d.returns().mean),
                    });
                    println!("{v}");
                    ExitCode::SUCCESS
                }
                Ok(d) => {
                    println!("{}", dataset_text(&d, &file.display().to_string()));
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e),
            },
        },
        Command::Belief {
            action:
                BeliefCommand::Train {
                    dataset,
                    kind,
                    delay,
                    steps,
                    config,
                    out,
                    force,
                },
        } => {
            let run = || -> Result<String, RlError> {
                if out.exists() && !force {
                    return Err(RlError::config(format!(
                        "--out {}: exists (use --force to replace it)",
                        out.display()
                    )));
                }
                if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
                    return Err(RlError::config(format!(
                        "--out {}: a model file is named *.safetensors",
                        out.display()
                    )));
                }
                let mut file = match &config {
                    Some(p) => {
                        let text = std::fs::read_to_string(p).map_err(|e| RlError::io(p, e))?;
                        crate::belief::BeliefFile::parse(&text, &p.display().to_string())?
                    }
                    None => crate::belief::BeliefFile::default(),
                };
                if let Some(k) = kind {
                    file.belief.kind = match k.as_str() {
                        "recursive" => crate::belief::BeliefKind::Recursive,
                        "gru" => crate::belief::BeliefKind::Gru,
                        _ => crate::belief::BeliefKind::Transformer,
                    };
                }
                if let Some(d) = delay {
                    file.belief.delay = d as usize;
                }
                if let Some(s) = steps {
                    file.train.steps = s as usize;
                }
                let data = crate::dataset::Dataset::load(&dataset)?;
                let started = std::time::Instant::now();
                let (belief, errors) = crate::belief::train_file(
                    &data,
                    &dataset,
                    file,
                    &out,
                    &mut |e| {
                        println!(
                            "step {:>7}: held-out MSE {:.5} (zero-order hold {:.5}, constant velocity {:.5})",
                            e.step, e.model, e.zero_order_hold, e.constant_velocity
                        )
                    },
                )?;
                let last = errors.last().expect("evaluated");
                let params = nn::Module::num_params(&belief.model);
                Ok(format!(
                    "{}: {} belief, Δ {}, {params} parameters, trained in {:.0} s; held-out MSE by horizon (normalised units): first {:.5}, middle {:.5}, last {:.5}",
                    out.display(),
                    belief.cfg.kind.name(),
                    belief.cfg.delay,
                    started.elapsed().as_secs_f64(),
                    last.model_by_horizon[0],
                    last.model_by_horizon[last.model_by_horizon.len() / 2],
                    last.model_by_horizon[last.model_by_horizon.len() - 1],
                ))
            };
            match run() {
                Ok(text) => {
                    println!("{text}");
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e),
            }
        }
        Command::List => {
            println!("algorithms (delayrl train --algo NAME):");
            for a in crate::registry::algorithms() {
                println!("  {:<13} {}", a.name, a.summary);
                println!("  {:<13}   implements: {}", "", a.paper);
                println!("  {:<13}   accepts: {}", "", a.accepts_text());
            }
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
        Command::Render {
            env,
            checkpoint,
            policy,
            seed,
            steps,
            frames,
            animate,
            out,
        } => match render(env, checkpoint, policy, seed, steps, frames, animate, &out) {
            Ok(msg) => {
                println!("{msg}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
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
            if reference.is_empty() {
                let spec = match EnvSpec::parse(&env) {
                    Ok(spec) => spec,
                    Err(e) => return fail(e),
                };
                return match envs::contract::check_contract(&|| spec.build_env(), 0) {
                    Ok(report) => {
                        print!("{report}");
                        if report.passed() {
                            ExitCode::SUCCESS
                        } else {
                            ExitCode::from(1)
                        }
                    }
                    Err(e) => fail(e),
                };
            }
            const REPLAYABLE: [&str; 8] = [
                "acrobot",
                "acrobot-nips",
                "cartpole",
                "pendulum",
                "ib",
                "hopper",
                "walker2d",
                "halfcheetah",
            ];
            if !REPLAYABLE.contains(&env.as_str()) {
                return fail(format!(
                    "check-env --env {env} --reference: reference files exist only for {}",
                    REPLAYABLE.join(", ")
                ));
            }
            let mut all_ok = true;
            for path in &reference {
                if matches!(env.as_str(), "hopper" | "walker2d" | "halfcheetah") {
                    match envs::check::check_walker_file(&env, path) {
                        Ok(sections) => {
                            println!("{}:", path.display());
                            for s in sections {
                                println!(
                                    "    {}: max deviation {:.1e} (tolerance {:.0e}) — {}",
                                    s.section,
                                    s.max_dev,
                                    s.tolerance,
                                    if s.passed() { "ok" } else { "MISMATCH" }
                                );
                                all_ok &= s.passed();
                            }
                        }
                        Err(e) => return fail(e),
                    }
                    continue;
                }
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

/// `delayrl render`: validates everything, renders, then writes the SVG atomically.
#[allow(clippy::too_many_arguments)]
fn render(
    env: Option<String>,
    checkpoint: Option<PathBuf>,
    policy: Option<PolicyArg>,
    seed: u64,
    steps: Option<u64>,
    frames: u64,
    animate: bool,
    out: &std::path::Path,
) -> Result<String, RlError> {
    use crate::render::{RenderOptions, RenderPolicy, load_agent, render_episode};
    if out.extension().is_none_or(|e| e != "svg") {
        return Err(RlError::config(format!(
            "--out {}: the drawing is an SVG; name the file *.svg",
            out.display()
        )));
    }
    let (spec, policy, source) = match checkpoint {
        Some(dir) => {
            let (cfg, agent) = load_agent(&dir)?;
            let run_spec = EnvSpec::parse(&cfg.env)?;
            let spec = match env {
                None => run_spec,
                Some(e) => {
                    let spec = EnvSpec::parse(&e)?;
                    let dims =
                        |s: &EnvSpec| crate::trainer::agent_dims(s).map(|d| (d.view_dim, d.space));
                    if spec.name != run_spec.name || dims(&spec)? != dims(&run_spec)? {
                        return Err(RlError::config(format!(
                            "--env {e}: the checkpoint's agent was trained on {} (its observations and actions differ)",
                            cfg.env
                        )));
                    }
                    spec
                }
            };
            (
                spec,
                RenderPolicy::Agent(agent),
                format!("{} agent from {}", cfg.algo, dir.display()),
            )
        }
        None => {
            let spec = EnvSpec::parse(env.as_deref().expect("clap requires --env"))?;
            match policy.unwrap_or(PolicyArg::Zero) {
                PolicyArg::Zero => (spec, RenderPolicy::Zero, "zero policy".to_string()),
                PolicyArg::Random => (spec, RenderPolicy::Random, "random policy".to_string()),
            }
        }
    };
    let opts = RenderOptions {
        seed,
        max_steps: steps.map(|s| s as usize),
        frames: frames as usize,
        animate,
    };
    let rendered = render_episode(&spec, policy, &opts)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| RlError::io(parent, e))?;
    }
    nn::write_atomic(out, rendered.svg.as_bytes())?;
    Ok(format!(
        "{} ({source}, seed {seed}): {} steps, return {:.1}{}, moved {:.2} m -> {}",
        rendered.env,
        rendered.steps,
        rendered.episode_return,
        if rendered.terminated {
            " (terminated)"
        } else {
            ""
        },
        rendered.distance,
        out.display()
    ))
}
