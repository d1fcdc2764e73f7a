//! Named crash points for the crash test (`tests/crash.rs`): places where a process can be made
//! to abort or hang, as a power cut or a stuck iteration would stop it, to show that every file
//! the project writes survives that. Without the environment variables they do nothing.

/// The environment variable that makes [`crash_point`] abort.
pub const CRASH_AT: &str = "SWARM_BENCH_CRASH_AT";
/// The environment variable that makes [`crash_point`] hang.
pub const STALL_AT: &str = "SWARM_BENCH_STALL_AT";

/// A named place where the crash test stops the process: with `SWARM_BENCH_CRASH_AT=NAME` the
/// process aborts at the first time it passes `NAME` (with `NAME#K`, the K-th time), as a crash
/// or a power cut would stop it there; with `SWARM_BENCH_STALL_AT=NAME[#K]` it hangs there, as
/// an iteration that never ends would. Without the variables this does nothing. The names:
/// `before-rename:FILE` (a file written whole beside its final name, for every atomic write),
/// `mid-append:log.csv` (half a log row written), `checkpoint:written` and
/// `checkpoint:between-renames` (the checkpoint folder swap), `final:before-files` (after the
/// last checkpoint, before the final policy and value files), `iteration:start`.
pub fn crash_point(name: &str) {
    static HITS: std::sync::Mutex<Vec<(String, usize)>> = std::sync::Mutex::new(Vec::new());
    for (var, stall) in [(CRASH_AT, false), (STALL_AT, true)] {
        let Ok(spec) = std::env::var(var) else { continue };
        let (target, k) =
            spec.split_once('#').map_or((spec.as_str(), 1), |(n, k)| (n, k.parse().unwrap_or(1)));
        if target != name {
            continue;
        }
        let mut hits = HITS.lock().unwrap_or_else(|e| e.into_inner());
        let n = match hits.iter_mut().find(|(n, _)| n == name) {
            Some((_, c)) => {
                *c += 1;
                *c
            }
            None => {
                hits.push((name.to_string(), 1));
                1
            }
        };
        drop(hits);
        if n == k && stall {
            eprintln!("stall point {name} (hit {n}): hanging");
            loop {
                std::thread::sleep(std::time::Duration::from_secs(3600));
            }
        }
        if n == k {
            eprintln!("crash point {name} (hit {n}): aborting");
            std::process::abort();
        }
    }
}
