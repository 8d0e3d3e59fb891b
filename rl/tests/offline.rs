//! The offline loop (`rl::offline`, algorithms.md §15) as a user meets it: `delayrl train
//! --dataset`, bit-exact resume of every offline learner, the views built from dataset
//! windows, the batched belief features, and bad input.

use std::fs;
use std::path::{Path, PathBuf};

use envs::{AgentView, EnvSpec};
use rl::belief::Belief;
use rl::common::offline::{Input, InputKind, StateNorm};
use rl::dataset::Dataset;
use rl::learner::OffPolicyLearner;
use rl::offline::{OfflineConfig, OfflineData, OfflineTrainer};

mod common;
use common::delayrl;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("offline_{name}"));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = delayrl(args);
    assert_eq!(code, 0, "{args:?}: {err}");
    out
}

/// A random Pendulum dataset of `steps` transitions (10 episodes per 2,000) in `dir`.
fn random_data(dir: &Path, steps: &str) -> PathBuf {
    let p = dir.join("random.safetensors");
    ok(&[
        "dataset",
        "make",
        "--kind",
        "random",
        "--env",
        "pendulum",
        "--steps",
        steps,
        "--seed",
        "3",
        "--out",
        s(&p),
    ]);
    p
}

const TINY_BELIEF: &str = "[belief]\nae_hidden = 8\nlatent = 8\nd_model = 8\nlayers = 1\nheads = 1\nd_ff = 8\n[train]\nbatch_size = 16\neval_every = 20\neval_windows = 20\nholdout_every = 5\n";

/// A tiny transformer belief over Δ = 4 trained on `data` for 40 steps.
fn tiny_belief(dir: &Path, data: &Path) -> PathBuf {
    tiny_belief_of(dir, data, "transformer")
}

/// A tiny belief of `kind` (transformer, recursive, gru) over Δ = 4, 40 steps.
fn tiny_belief_of(dir: &Path, data: &Path, kind: &str) -> PathBuf {
    let cfg = dir.join("belief.toml");
    fs::write(&cfg, TINY_BELIEF).unwrap();
    let out = dir.join(format!("belief-{kind}.safetensors"));
    ok(&[
        "belief",
        "train",
        "--dataset",
        s(data),
        "--kind",
        kind,
        "--delay",
        "4",
        "--steps",
        "40",
        "--config",
        s(&cfg),
        "--out",
        s(&out),
    ]);
    out
}

/// Every file under `dir` with its bytes.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// 80 gradient steps in one go equal 40, then a resume to 80, file for file (the wall-clock
/// files aside): networks, optimisers, the loop's RNG, the logs — and for DT-CORL its pool
/// and its still-training belief.
fn resume_is_bit_exact(algo: &str, agent: &str, belief: bool) {
    resume_is_bit_exact_with(algo, agent, belief.then_some("transformer"));
}

fn resume_is_bit_exact_with(algo: &str, agent: &str, belief: Option<&str>) {
    let dir = scratch(&format!("resume_{algo}_{}", agent.len()));
    let data = random_data(&dir, "2000");
    let belief_line = match belief {
        Some(kind) => format!("belief = \"{}\"\n", s(&tiny_belief_of(&dir, &data, kind))),
        None => String::new(),
    };
    let cfg = dir.join("run.toml");
    fs::write(
        &cfg,
        format!(
            "algo = \"{algo}\"\nenv = \"pendulum:delay=4\"\n[trainer]\ndataset = \"{}\"\neval_every = 20\neval_episodes = 2\n[agent]\n{belief_line}{agent}",
            s(&data)
        ),
    )
    .unwrap();
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "80",
        "--out",
        s(&whole),
        "--quiet",
    ]);
    ok(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "40",
        "--out",
        s(&parts),
        "--quiet",
    ]);
    ok(&[
        "train",
        "--resume",
        "--steps",
        "80",
        "--out",
        s(&parts),
        "--quiet",
    ]);
    let (a, b) = (tree(&whole), tree(&parts));
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    let diff: Vec<&String> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.1 != y.1 && x.0 != "summary.json" && !x.0.ends_with("run.json"))
        .map(|(x, _)| &x.0)
        .collect();
    assert!(
        diff.is_empty(),
        "{algo}: the resumed run differs in {diff:?}"
    );
}

#[test]
fn bc_resume_is_bit_exact() {
    resume_is_bit_exact("aug-bc", "hidden = [16, 16]\nbatch_size = 32\n", false);
}

#[test]
fn cql_resume_is_bit_exact() {
    resume_is_bit_exact(
        "aug-cql",
        "actor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nbatch_size = 32\ncql_samples = 3\n",
        false,
    );
}

#[test]
fn iql_resume_is_bit_exact() {
    // the cosine schedule spans the run's steps, so extending a run changes it: off here
    resume_is_bit_exact(
        "belief-iql",
        "hidden = [16, 16]\nbatch_size = 32\ncosine_lr = false\n",
        true,
    );
}

#[test]
fn dtcorl_resume_is_bit_exact() {
    resume_is_bit_exact(
        "dtcorl",
        "synthetic_batch = 16\nregenerate_every = 20\nregeneration_windows = 10\nbelief_steps = 3\nbelief_batch = 8\neval_windows = 10\nholdout_every = 5\n[agent.cql]\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nbatch_size = 16\ncql_samples = 3\n",
        true,
    );
}

/// A run folder says what the offline run was and its normalised score needs both
/// references: the random dataset records only the random return, so it has none.
#[test]
fn an_offline_run_reports_its_dataset_steps_and_no_score_without_an_expert() {
    let dir = scratch("summary");
    let data = random_data(&dir, "2000");
    let out = dir.join("run");
    ok(&[
        "train",
        "--algo",
        "bc",
        "--env",
        "pendulum:delay=2",
        "--dataset",
        s(&data),
        "--steps",
        "50",
        "--out",
        s(&out),
        "--quiet",
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 50);
    assert_eq!(summary["episodes"], 0);
    assert!(summary.get("final_normalised_score").is_none());
    let config = fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        config.contains(&format!("dataset = \"{}\"", s(&data))),
        "{config}"
    );
}

#[test]
fn bad_offline_input_is_one_line_and_exit_2() {
    let dir = scratch("bad");
    let data = random_data(&dir, "2000");
    let mut bytes = fs::read(&data).unwrap();
    let n = bytes.len();
    bytes[n - 5] ^= 0x40; // inside the last array: the checksum catches it
    let corrupt = dir.join("corrupt.safetensors");
    fs::write(&corrupt, &bytes).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "--algo".into(),
                "cql".into(),
                "--dataset".into(),
                s(&corrupt).into(),
            ],
            "corrupt",
        ),
        (
            vec![
                "--algo".into(),
                "cql".into(),
                "--dataset".into(),
                "nope.safetensors".into(),
            ],
            "no such file",
        ),
        (
            vec![
                "--algo".into(),
                "sac".into(),
                "--dataset".into(),
                s(&data).into(),
            ],
            "learns online",
        ),
        (vec!["--algo".into(), "iql".into()], "needs a dataset"),
        (
            vec![
                "--algo".into(),
                "belief-cql".into(),
                "--dataset".into(),
                s(&data).into(),
            ],
            "needs a trained belief",
        ),
    ];
    for (extra, want) in cases {
        let out = dir.join("out");
        let mut args: Vec<&str> = vec!["train", "--env", "pendulum:delay=4", "--out", s(&out)];
        args.extend(extra.iter().map(|x| x.as_str()));
        let (code, _, err) = delayrl(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    // an env whose sizes the data does not fit
    let (code, _, err) = delayrl(&[
        "train",
        "--algo",
        "bc",
        "--env",
        "hopper:delay=4",
        "--dataset",
        s(&data),
        "--out",
        s(&dir.join("o2")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("|S| = 3"), "{err}");
}

/// The replay of an offline run holds the augmented states of the dataset's windows:
/// x_k = (s_{max(0,k−Δ)}, a_{k−Δ}, …, a_{k−1}) with the episode's start actions first.
#[test]
fn augmented_views_are_built_from_dataset_windows() {
    let dir = scratch("views");
    let path = random_data(&dir, "400");
    let spec = EnvSpec::parse("pendulum:delay=3").unwrap();
    let cfg = OfflineConfig {
        dataset: s(&path).into(),
        normalize_states: false,
        ..OfflineConfig::default()
    };
    let od = OfflineData::load(&cfg, &spec).unwrap();
    let dims = rl::trainer::agent_dims(&spec).unwrap();
    let norm = StateNorm {
        mean: od.state_mean.clone(),
        std: od.state_std.clone(),
    };
    let input = Input::new(InputKind::Augmented, &dims, norm, None).unwrap();
    let bc = rl::algorithms::bc::Bc::new(&dims, rl::algorithms::bc::BcConfig::default(), input, 1)
        .unwrap();
    let t = OfflineTrainer::new(&spec, bc, &cfg, od.clone()).unwrap();
    let data: &Dataset = &od.data;
    let slots = t.replay().slots_in_order();
    assert_eq!(slots.len(), data.len());
    let batch = t.replay().gather(&slots);
    let view = batch.view().data();
    let w = 3 + 3;
    for k in [0usize, 1, 2, 3, 10, 199, 200, 203, 399] {
        let ep_start = (k / 200) * 200;
        let j = k - ep_start;
        let x = &view[k * w..(k + 1) * w];
        let s_obs = data.observation(ep_start + j.saturating_sub(3));
        assert_eq!(&x[..3], s_obs, "row {k}: observed state");
        for i in 0..3 {
            let idx = j as isize - 3 + i as isize;
            if idx >= 0 {
                assert_eq!(
                    x[3 + i],
                    data.action(ep_start + idx as usize)[0],
                    "row {k} action {i}"
                );
            } else {
                // a start action: uniform in the box, not a data action
                assert!((-2.0..=2.0).contains(&x[3 + i]), "row {k} start action {i}");
            }
        }
    }
}

/// `Belief::current_states` (the offline loop's batched features) equals `current_state`
/// view by view, for views with every number of real actions (the masked start).
#[test]
fn batched_belief_features_equal_one_view_at_a_time() {
    let dir = scratch("features");
    let data = random_data(&dir, "2000");
    let belief = Belief::load(&tiny_belief(&dir, &data)).unwrap();
    let d = Dataset::load(&data).unwrap();
    let views: Vec<AgentView> = (0..9)
        .map(|k| {
            let real = k % 5; // 0..=4 real actions after padding
            let mut actions = vec![0.0f32; 4 - real];
            let mut mask = vec![false; 4 - real];
            for i in 0..real {
                actions.push(d.action(10 + k + i)[0]);
                mask.push(true);
            }
            AgentView {
                t: k,
                observed: d.observation(10 + k).to_vec(),
                actions,
                mask,
                delay: 4,
                fresh: None,
                kappa_beta: None,
            }
        })
        .collect();
    let batched = belief.current_states(&views);
    for (v, b) in views.iter().zip(&batched) {
        let one = belief.current_state(v);
        for (x, y) in one.iter().zip(b) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + x.abs()), "{one:?} vs {b:?}");
        }
    }
}

/// What the learner gets is what the loop loaded: a belief learner's features column is
/// b(view) of each row's decision, unnormalised.
#[test]
fn belief_features_of_the_replay_are_the_beliefs_forecasts() {
    let dir = scratch("replay_features");
    let data = random_data(&dir, "2000");
    let belief = Belief::load(&tiny_belief(&dir, &data)).unwrap();
    let spec = EnvSpec::parse("pendulum:delay=4,start=masked").unwrap();
    let cfg = OfflineConfig {
        dataset: s(&data).into(),
        ..OfflineConfig::default()
    };
    let od = OfflineData::load(&cfg, &spec).unwrap();
    let dims = rl::trainer::agent_dims(&spec).unwrap();
    let norm = StateNorm {
        mean: od.state_mean.clone(),
        std: od.state_std.clone(),
    };
    let input = Input::new(InputKind::Belief, &dims, norm, Some(belief.clone())).unwrap();
    let bc = rl::algorithms::bc::Bc::new(&dims, rl::algorithms::bc::BcConfig::default(), input, 1)
        .unwrap();
    assert_eq!(bc.columns().features, Some(3));
    let t = OfflineTrainer::new(&spec, bc, &cfg, od.clone()).unwrap();
    let batch = t.replay().gather(&t.replay().slots_in_order());
    let f = batch.features().data();
    let d = &od.data;
    for k in [0usize, 2, 4, 7, 150] {
        let real = k.min(4);
        let mut actions = vec![0.0f32; 4 - real];
        let mut mask = vec![false; 4 - real];
        for i in k - real..k {
            actions.push(d.action(i)[0]);
            mask.push(true);
        }
        let view = AgentView {
            t: k,
            observed: d.observation(k.saturating_sub(4)).to_vec(),
            actions,
            mask,
            delay: 4,
            fresh: None,
            kappa_beta: None,
        };
        let want = belief.current_state(&view);
        for (x, y) in want.iter().zip(&f[k * 3..k * 3 + 3]) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + x.abs()), "row {k}: {want:?}");
        }
    }
}

/// Records the views it acts on; its update does nothing.
struct Probe {
    views: Vec<AgentView>,
    actions: Vec<envs::Action>,
}

impl rl::learner::Policy for Probe {
    fn act(
        &mut self,
        view: &AgentView,
        _: rl::learner::Mode,
        _: rl::learner::Clock,
        rng: &mut rand::rngs::Xoshiro256PlusPlus,
    ) -> envs::Action {
        use rand::RngExt;
        let a = envs::Action::F32(vec![rng.random_range(-2.0..2.0)]);
        self.views.push(view.clone());
        self.actions.push(a.clone());
        a
    }
}

impl OffPolicyLearner for Probe {
    fn columns(&self) -> rl::replay::Columns {
        rl::replay::Columns {
            view: true,
            ..Default::default()
        }
    }
    fn action_coding(&self) -> rl::replay::ActionCoding {
        rl::replay::ActionCoding::Continuous { dim: 1 }
    }
    fn gamma(&self) -> f64 {
        0.99
    }
    fn batch_size(&self) -> usize {
        1
    }
    fn learn(
        &mut self,
        _: &rl::replay::Batch,
        _: rl::learner::UpdateContext,
        _: &mut rand::rngs::Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        Vec::new()
    }
    fn update(
        &mut self,
        _: &mut rl::replay::Replay,
        _: rl::learner::UpdateContext,
        _: &mut rand::rngs::Xoshiro256PlusPlus,
    ) {
    }
    fn save(&self, _: &Path) -> Result<(), rl::RlError> {
        Ok(())
    }
    fn load(&mut self, _: &Path) -> Result<(), rl::RlError> {
        Ok(())
    }
}

/// The firewall of the offline loop: an offline learner is only ever evaluated through the
/// delay layer's views — each one equal, bit for bit, to what an independent delay layer on
/// the evaluation episode's seed shows after the same actions.
#[test]
fn offline_evaluation_acts_on_the_delay_layers_views_only() {
    let dir = scratch("firewall");
    let path = random_data(&dir, "400");
    let spec = EnvSpec::parse("pendulum:delay=6").unwrap();
    let cfg = OfflineConfig {
        dataset: s(&path).into(),
        total_steps: 4,
        eval_every: 2,
        eval_episodes: 2,
        seed: 7,
        ..OfflineConfig::default()
    };
    let od = OfflineData::load(&cfg, &spec).unwrap();
    let probe = Probe {
        views: Vec::new(),
        actions: Vec::new(),
    };
    let mut t = OfflineTrainer::new(&spec, probe, &cfg, od).unwrap();
    use rl::learner::Learner;
    t.run_until(4, &mut |_, _| Ok(())).unwrap();
    assert_eq!(t.evaluations().len(), 2);
    let (views, actions) = (&t.agent.views, &t.agent.actions);
    let mut k = 0;
    for _eval in 0..2 {
        for ep in 0..2u64 {
            let mut env = spec.build_delayed().unwrap();
            let mut v = env.reset(Some(rl::learner::eval_seed(7).wrapping_add(ep)));
            loop {
                assert_eq!(&v, &views[k], "episode {ep}, decision {}", v.t);
                let step = env.step(&actions[k]).unwrap();
                k += 1;
                if step.terminated || step.truncated {
                    break;
                }
                v = step.view;
            }
        }
    }
    assert_eq!(k, views.len());
}

#[test]
fn dtcorl_v2_resume_is_bit_exact() {
    resume_is_bit_exact(
        "dtcorl",
        "variant = \"v2\"\nregenerate_every = 20\neval_windows = 10\nholdout_every = 5\n[agent.cql]\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nbatch_size = 16\n",
        true,
    );
}

/// The Belief-* baselines take any of the three beliefs: with DT-CORL's GRU baseline,
/// `belief-cql` trains and resumes bit-exactly.
#[test]
fn belief_cql_with_a_gru_belief_resumes_bit_exactly() {
    resume_is_bit_exact_with(
        "belief-cql",
        "actor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nbatch_size = 32\ncql_samples = 3\n",
        Some("gru"),
    );
}
