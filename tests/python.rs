//! The Python package's suites (python/tests) from `cargo test`: builds a virtual environment
//! under target/python-venv with the package (maturin, release mode), pytest, gymnasium,
//! pettingzoo, numpy and mypy from the registry, and runs pytest with the `swarm-bench` binary
//! these tests were built beside. Without Python 3.10+ and its venv module the test is skipped
//! with the reason; under `CI=true` it fails instead.

use dme_suite::fixtures::swarm_bench_bin;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The packages the suites need beside ours (pytest, the frameworks, numpy, mypy for stubtest).
const TEST_PACKAGES: &[&str] =
    &["pytest>=8", "gymnasium>=1.0,<2", "pettingzoo>=1.24", "numpy>=1.24", "mypy>=1.10"];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Skips (or, under CI, fails) with `reason`.
fn unavailable(reason: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true and the Python suites cannot run: {reason}");
    }
    eprintln!("skipping the Python suites: {reason}");
}

fn run(cmd: &mut Command, what: &str) -> bool {
    match cmd.status() {
        Ok(s) if s.success() => true,
        Ok(s) => panic!("{what} failed ({s})"),
        Err(e) => panic!("{what} did not start: {e}"),
    }
}

/// A Python 3.10+ with venv, or why there is none.
fn python() -> Result<PathBuf, String> {
    let exe = std::env::var_os("PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into());
    let probe = Command::new(&exe)
        .args(["-c", "import sys, venv, ensurepip; assert sys.version_info >= (3, 10)"])
        .output()
        .map_err(|e| format!("no {} ({e})", exe.display()))?;
    if !probe.status.success() {
        return Err(format!(
            "{} is not Python 3.10+ with venv and ensurepip: {}",
            exe.display(),
            String::from_utf8_lossy(&probe.stderr).trim()
        ));
    }
    Ok(exe)
}

fn venv_python(venv: &Path) -> PathBuf {
    if cfg!(windows) {
        venv.join("Scripts").join("python.exe")
    } else {
        venv.join("bin").join("python")
    }
}

#[test]
fn python_suites() {
    let python = match python() {
        Ok(p) => p,
        Err(reason) => return unavailable(&reason),
    };
    let root = repo();
    let venv = root.join("target").join("python-venv");
    let py = venv_python(&venv);
    if !py.exists() {
        run(Command::new(&python).args(["-m", "venv"]).arg(&venv), "python3 -m venv");
    }
    let pip = |args: &[&str], what: &str| {
        run(
            Command::new(&py)
                .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
                .args(args),
            what,
        )
    };
    pip(TEST_PACKAGES, "pip install of the test packages");
    // the README's install command: builds the extension in release mode into this venv
    pip(&["--force-reinstall", "--no-deps", "./python"], "pip install ./python");
    run(
        Command::new(&py)
            .args(["-m", "pytest", "-q", "python/tests", "-p", "no:cacheprovider"])
            .env("SWARM_BENCH_BIN", swarm_bench_bin())
            .current_dir(&root),
        "pytest python/tests",
    );
}
