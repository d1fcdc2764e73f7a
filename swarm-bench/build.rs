//! Records the git commit the binary is built from (`SWARM_BENCH_COMMIT`, with `-dirty` when
//! tracked files differ from it; `unknown` outside a checkout) for experiment metadata.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]);
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let value = match commit {
        Some(c) if dirty => format!("{c}-dirty"),
        Some(c) => c,
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=SWARM_BENCH_COMMIT={value}");
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        let head_ref = git(&["rev-parse", "--symbolic-full-name", "HEAD"]).unwrap_or_default();
        // (a path that does not exist would make cargo rerun this script on every build)
        for f in ["HEAD", "index", "packed-refs", head_ref.as_str()] {
            let p = std::path::Path::new(&git_dir).join(f);
            if !f.is_empty() && p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
    for d in ["src", "../dme/src"] {
        println!("cargo:rerun-if-changed={d}");
    }
}
