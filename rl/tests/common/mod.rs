//! Helpers shared by the command-line tests.
#![allow(dead_code)]

use std::process::Command;

/// Runs the `delayrl` binary: (exit code, stdout, stderr).
pub fn delayrl(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_delayrl"))
        .args(args)
        .output()
        .expect("run delayrl");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}
pub mod grid;
pub mod replay;

/// Writes `text` to `path` (creating its folder) and returns the path as a string.
pub fn write_file<'a>(path: &'a std::path::Path, text: &str) -> &'a str {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).unwrap();
    }
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap()
}

/// The cargo target folder (venvs for tests live under it).
pub fn target_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("CARGO_TARGET_TMPDIR is <target>/tmp")
        .to_path_buf()
}

/// The last `lines` lines of `text`.
pub fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// `target/<name>`: a Python venv with `packages` (pinned pip specs) installed, created only
/// when missing; a stamp file naming the packages marks a finished install, so an
/// interrupted one is redone. Needs python3 with venv, and PyPI on the first run.
pub fn python_venv(name: &str, packages: &[&str]) -> std::path::PathBuf {
    use std::fs;
    use std::process::Command;
    let venv = target_dir().join(name);
    let stamp = venv.join(format!(".installed-{}", packages.join("+")));
    if stamp.is_file() && venv.join("bin/python").is_file() {
        return venv;
    }
    let _ = fs::remove_dir_all(&venv);
    let t = std::time::Instant::now();
    eprintln!("installing {packages:?} into {} (once)", venv.display());
    let out = Command::new("python3")
        .args(["-m", "venv", venv.to_str().unwrap()])
        .output()
        .unwrap_or_else(|e| panic!("this test needs python3 (with venv) on PATH: {e}"));
    assert!(
        out.status.success(),
        "python3 -m venv {} failed (on Debian: apt-get install python3-venv):\n{}",
        venv.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(venv.join("bin/python"))
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .args(["--retries", "2", "--timeout", "30"])
        .args(packages)
        .output()
        .expect("run pip");
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let offline = [
            "NewConnectionError",
            "Temporary failure in name resolution",
            "Network is unreachable",
            "Connection refused",
            "ConnectTimeout",
            "ReadTimeout",
            "timed out",
            "ProxyError",
            "SSLError",
            "No matching distribution found",
            "Could not find a version",
        ]
        .iter()
        .any(|n| err.contains(n));
        let _ = fs::remove_dir_all(&venv);
        if offline {
            panic!(
                "pip cannot reach PyPI to install {packages:?}: this test needs network access to https://pypi.org \
                 on its first run (or a venv made by hand: python3 -m venv {v} && {v}/bin/pip install {p}).\npip said:\n{}",
                tail(&err, 15),
                v = venv.display(),
                p = packages.join(" ")
            );
        }
        panic!("pip install {packages:?} failed:\n{}", tail(&err, 30));
    }
    fs::write(&stamp, "").unwrap();
    eprintln!(
        "installed {packages:?} in {:.0} s",
        t.elapsed().as_secs_f64()
    );
    venv
}
