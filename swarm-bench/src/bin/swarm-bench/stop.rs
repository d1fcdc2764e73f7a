//! Stop requests: Ctrl-C and SIGTERM let the runs in progress finish their iteration and write a
//! checkpoint; a second request, or the end of the grace period, ends the process anyway.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the first stop request; the training loops poll it.
pub static STOP: AtomicBool = AtomicBool::new(false);

/// How long a stop request waits for the iteration in progress to finish and checkpoint; then
/// the process ends anyway, keeping the last checkpoint written. `SWARM_BENCH_STOP_GRACE`
/// (seconds) changes it.
fn stop_grace() -> std::time::Duration {
    let secs =
        std::env::var("SWARM_BENCH_STOP_GRACE").ok().and_then(|s| s.parse().ok()).unwrap_or(120);
    std::time::Duration::from_secs(secs)
}

/// Installs the handler: a stop request ends the process in bounded time whatever an iteration
/// costs.
pub fn set_stop_handler() -> Result<(), ctrlc::Error> {
    ctrlc::set_handler(|| {
        // (ctrlc calls this on its own thread, not in the signal handler: printing is safe)
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!(
                "\nsecond interrupt: aborting without a checkpoint (the last one written is kept)"
            );
            std::process::exit(130);
        }
        let grace = stop_grace();
        eprintln!(
            "\ninterrupted: finishing this iteration, then writing a checkpoint (interrupt again \
                to abort; aborting by itself after {} s)",
            grace.as_secs()
        );
        std::thread::spawn(move || {
            std::thread::sleep(grace);
            eprintln!(
                "the iteration did not finish within {} s: aborting (the last checkpoint \
                written is kept)",
                grace.as_secs()
            );
            std::process::exit(130);
        });
    })
}
