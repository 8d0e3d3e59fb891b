//! scripts/ray_grid.py on a real Ray cluster: the test installs Ray into a venv under
//! target/ (once; `target/venv-ray`), starts a one-machine cluster (`ray start --head
//! --block`, two CPUs, no dashboard, a token of its own), runs the tiny grid
//! `adrl-toy --quick --seeds 1` through the launcher — one cell's first attempt killed
//! mid-run, as a preempted node would, so Ray retries it — and checks the table, the
//! report and every cell are those of a single-process `delayrl reproduce`. The cluster is
//! stopped at the end, also when the test fails.
//!
//! Needs python3 (3.9+) with venv, and network access to PyPI on the first run.

use std::fs;
use std::hash::{BuildHasher, Hasher};
use std::io::Read as _;
use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt as _;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::grid::*;
use common::tail;

/// The Ray release the test installs (wheels for CPython 3.9–3.13 on x86_64 and aarch64).
const RAY: &str = "ray==2.61.0";

fn free_port() -> TcpListener {
    TcpListener::bind("127.0.0.1:0").unwrap()
}

/// A token of the cluster's own (Ray ≥ 2.5x wants token authentication by default).
fn token() -> String {
    let s = std::collections::hash_map::RandomState::new();
    (0..4)
        .map(|k| {
            let mut h = s.build_hasher();
            h.write_u64(k);
            let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
            h.write_u128(now.map_or(0, |d| d.as_nanos()));
            format!("{:016x}", h.finish())
        })
        .collect()
}

/// A one-machine Ray cluster, `ray start --head --block` in a process group of its own;
/// dropping it kills that group (and anything still running from its temp folder).
struct Cluster {
    child: Child,
    address: String,
    temp: PathBuf,
    env: Vec<(String, String)>,
}

impl Cluster {
    fn start(venv: &Path, log: &Path) -> Cluster {
        // Ray's unix sockets live under --temp-dir: keep its path short
        let temp = std::env::temp_dir().join(format!("delayrl-ray-{}", std::process::id()));
        let _ = fs::remove_dir_all(&temp);
        fs::create_dir_all(&temp).unwrap();
        let token_file = temp.join("auth_token");
        fs::write(&token_file, token()).unwrap();
        let env = vec![
            (
                "RAY_AUTH_TOKEN_PATH".to_string(),
                token_file.display().to_string(),
            ),
            ("RAY_USAGE_STATS_ENABLED".into(), "0".into()),
        ];
        let ports: Vec<TcpListener> = (0..2).map(|_| free_port()).collect();
        let port = |k: usize| ports[k].local_addr().unwrap().port().to_string();
        let (gcs, agent) = (port(0), port(1));
        drop(ports);
        let log_file = fs::File::create(log).unwrap();
        let child = Command::new(venv.join("bin/ray"))
            .args(["start", "--head", "--block", "--node-ip-address=127.0.0.1"])
            .arg(format!("--port={gcs}"))
            .arg(format!("--dashboard-agent-listen-port={agent}"))
            .args([
                "--num-cpus=2",
                "--include-dashboard=false",
                "--disable-usage-stats",
            ])
            .arg("--object-store-memory=100000000")
            .arg(format!("--temp-dir={}", temp.display()))
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(log_file.try_clone().unwrap())
            .stderr(log_file)
            .process_group(0)
            .spawn()
            .expect("start ray");
        let mut cluster = Cluster {
            child,
            address: format!("127.0.0.1:{gcs}"),
            temp,
            env,
        };
        let t = Instant::now();
        loop {
            let text = fs::read_to_string(log).unwrap_or_default();
            if text.contains("Ray runtime started") {
                break;
            }
            if let Some(status) = cluster.child.try_wait().unwrap() {
                panic!("ray start exited ({status}):\n{}", tail(&text, 30));
            }
            assert!(
                t.elapsed() < Duration::from_secs(120),
                "ray start: not up after 120 s:\n{}",
                tail(&text, 30)
            );
            std::thread::sleep(Duration::from_millis(200));
        }
        eprintln!(
            "ray_grid: cluster up at {} in {:.1} s",
            cluster.address,
            t.elapsed().as_secs_f64()
        );
        cluster
    }

    /// Pids of processes still running from the cluster's temp folder (its workers, agents).
    fn leftovers(&self) -> Vec<u32> {
        let needle = self.temp.display().to_string();
        let Ok(dir) = fs::read_dir("/proc") else {
            return Vec::new();
        };
        dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
            .filter(|pid| {
                let mut cmd = Vec::new();
                fs::File::open(format!("/proc/{pid}/cmdline"))
                    .and_then(|mut f| f.read_to_end(&mut cmd))
                    .is_ok()
                    && String::from_utf8_lossy(&cmd).contains(&needle)
                    && !fs::read_to_string(format!("/proc/{pid}/stat"))
                        .unwrap_or_default()
                        .contains(") Z ")
            })
            .collect()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let kill = |target: String| {
            let _ = Command::new("kill")
                .args(["-KILL", "--", &target])
                .stderr(Stdio::null())
                .status();
        };
        kill(format!("-{}", self.child.id()));
        let _ = self.child.wait();
        // workers and agents that left the group die with their raylet; make sure
        let t = Instant::now();
        loop {
            let left = self.leftovers();
            if left.is_empty() {
                break;
            }
            if t.elapsed() > Duration::from_secs(5) {
                left.iter().for_each(|p| kill(p.to_string()));
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        let _ = fs::remove_dir_all(&self.temp);
    }
}

#[test]
fn ray_grid_gives_the_single_process_tables() {
    let t = Instant::now();
    let venv = common::python_venv("venv-ray", &[RAY]);
    let installed = t.elapsed();
    let dir = scratch("ray_grid", "toy");
    // the single-process run, while the cluster starts
    let single = dir.join("single");
    let reference = Command::new(env!("CARGO_BIN_EXE_delayrl"))
        .args(TOY)
        .args([
            "--seeds",
            "1",
            "--out",
            s(&single),
            "--quiet",
            "--jobs",
            "1",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let cluster = Cluster::start(&venv, &dir.join("ray-start.log"));
    // delayrl as the tasks run it, but the first attempt of one cell is killed once it has
    // written a checkpoint: Ray retries the task, which resumes the cell
    let victim = toy_cells(1)[4]["id"].as_str().unwrap().to_string();
    let ray_out = dir.join("ray");
    let wrapper = dir.join("delayrl-preempted-once");
    let script = format!(
        r#"#!/bin/sh
# delayrl, but the first run of cell {victim} is killed at its first checkpoint (preempted)
case " $* " in *" --cell {victim} "*)
  if mkdir "{marker}" 2>/dev/null; then
    "{bin}" "$@" & pid=$!
    while [ ! -d "{checkpoint}" ] && kill -0 $pid 2>/dev/null; do sleep 0.05; done
    kill -9 $pid && touch "{marker}/killed"
    wait $pid; exit $?
  fi;;
esac
exec "{bin}" "$@"
"#,
        marker = dir.join("preempted").display(),
        checkpoint = ray_out
            .join("cells")
            .join(&victim)
            .join("checkpoint")
            .display(),
        bin = env!("CARGO_BIN_EXE_delayrl"),
    );
    fs::write(&wrapper, script).unwrap();
    fs::set_permissions(&wrapper, fs::Permissions::from_mode(0o755)).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/ray_grid.py");
    let launcher = Command::new(venv.join("bin/python"))
        .arg(&script)
        .args(["adrl-toy", "--quick", "--seeds", "1", "--out", s(&ray_out)])
        .args(["--address", &cluster.address, "--delayrl", s(&wrapper)])
        .envs(cluster.env.iter().map(|(k, v)| (k, v)))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (code, stdout, stderr) = wait_with_limit(launcher, Duration::from_secs(150), "ray_grid.py");
    assert_eq!(
        code,
        0,
        "ray_grid.py failed:\n{stdout}\n{}",
        tail(&stderr, 40)
    );
    assert!(stdout.contains("8 cells in"), "{stdout}");
    assert!(
        dir.join("preempted/killed").is_file(),
        "the first attempt of {victim} was not killed mid-run"
    );
    drop(cluster);
    let (code, _, err) = wait_with_limit(reference, Duration::from_secs(120), "reproduce");
    assert_eq!(code, 0, "{err}");
    assert_same_files(
        &tables(&ray_out),
        &tables(&single),
        "Ray tasks vs single process",
    );
    assert_same_files(
        &tree_without_wall_clock(&ray_out.join("cells")),
        &tree_without_wall_clock(&single.join("cells")),
        "the cells run by Ray vs by one process",
    );
    eprintln!(
        "ray_grid: {:.1} s ({:.1} s of it installing Ray)",
        t.elapsed().as_secs_f64(),
        installed.as_secs_f64()
    );
}
