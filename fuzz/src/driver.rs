//! Runs a campaign's inputs in child processes: each child works through a range of inputs
//! under an address-space limit, reporting on stdout when it starts and ends each one. A child
//! that aborts (an allocation the limit refuses, a signal) or stops reporting for longer than
//! the timeout is killed if need be, its input in flight recorded as a finding, and a new child
//! goes on from the next input.

use super::{mutate, Finding, FindingKind, Report, Target, Verdict};
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The environment variable that makes a process a fuzz child: `TARGET SEED FIRST END`.
pub const CHILD_ENV: &str = "DME_FUZZ_CHILD";
/// The address-space limit of every child (and of the processes it starts).
pub const MEMORY_LIMIT: u64 = 1 << 30;
/// Longest time one input may run.
pub const TIMEOUT: Duration = Duration::from_secs(10);
/// Inputs per child process (a new one starts after a crash, from the next input).
const BATCH: usize = 500;
const MARK: &str = "\u{1f}FUZZ";

/// A campaign: `inputs` inputs of one target from `seed`.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// The target's name.
    pub target: String,
    /// How many inputs (the corpus first, then mutants).
    pub inputs: usize,
    /// Seed of the mutations.
    pub seed: u64,
}

/// Runs `campaign` in children started by `relaunch` (a command that starts this same program
/// in a way that reaches [`child_main`]; the driver adds the environment variable).
pub fn run_campaign(
    campaign: &Campaign,
    relaunch: &dyn Fn() -> Command,
) -> std::io::Result<Report> {
    let t = Instant::now();
    let mut report =
        Report { target: campaign.target.clone(), inputs: campaign.inputs, ..Report::default() };
    let mut next = 0;
    while next < campaign.inputs {
        let end = (next + BATCH).min(campaign.inputs);
        next = run_child(campaign, next, end, relaunch, &mut report)?;
        report.children += 1;
    }
    report.seconds = t.elapsed().as_secs_f64();
    Ok(report)
}

enum Line {
    Start(usize),
    Done(usize, Verdict),
}

fn parse(line: &str) -> Option<Line> {
    let rest = line.strip_prefix(MARK)?.trim_start();
    let mut parts = rest.splitn(3, ' ');
    let (what, index) = (parts.next()?, parts.next()?.parse().ok()?);
    let message = parts.next().unwrap_or("").to_string();
    Some(match what {
        "start" => Line::Start(index),
        "accepted" => Line::Done(index, Verdict::Accepted),
        "rejected" => Line::Done(index, Verdict::Rejected(message)),
        "wrong" => Line::Done(index, Verdict::Wrong(message)),
        "panic" => Line::Done(index, Verdict::Panic(message)),
        _ => return None,
    })
}

/// One child over `first..end`; returns where the next child starts.
fn run_child(
    campaign: &Campaign,
    first: usize,
    end: usize,
    relaunch: &dyn Fn() -> Command,
    report: &mut Report,
) -> std::io::Result<usize> {
    let mut cmd = relaunch();
    // without a backtrace, the end of stderr is the abort's own message
    cmd.env(CHILD_ENV, format!("{} {} {first} {end}", campaign.target, campaign.seed))
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn()?;
    let stdout = child.stdout.take().expect("piped");
    let mut stderr = child.stderr.take().expect("piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if let Some(l) = parse(&line) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        }
    });
    let err_tail = std::thread::spawn(move || {
        let mut buf = Vec::new();
        let _ = stderr.read_to_end(&mut buf);
        let text = String::from_utf8_lossy(&buf).into_owned();
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        lines[lines.len().saturating_sub(3)..].join(" | ")
    });
    let mut current: Option<usize> = None;
    let mut deadline = Instant::now() + TIMEOUT;
    let mut done_upto = first;
    loop {
        match rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(Line::Start(i)) => {
                current = Some(i);
                deadline = Instant::now() + TIMEOUT;
            }
            Ok(Line::Done(i, v)) => {
                current = None;
                done_upto = i + 1;
                report.record(i, v);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let _ = child.kill();
                let _ = child.wait();
                let i = current.unwrap_or(done_upto);
                report.findings.push(Finding {
                    index: i,
                    kind: FindingKind::Timeout,
                    message: format!("no result after {} s", TIMEOUT.as_secs()),
                });
                return Ok(i + 1);
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let status = child.wait()?;
                let tail = err_tail.join().unwrap_or_default();
                if status.success() && current.is_none() && done_upto == end {
                    return Ok(end);
                }
                let i = current.unwrap_or(done_upto);
                report.findings.push(Finding {
                    index: i,
                    kind: FindingKind::Abort,
                    message: format!("{status}: {tail}"),
                });
                return Ok(i + 1);
            }
        }
    }
}

/// In a process started by [`run_campaign`] (the environment variable set), runs its inputs of
/// one of `targets` and exits; otherwise returns at once.
pub fn child_main(targets: &[&dyn Target]) {
    let Ok(spec) = std::env::var(CHILD_ENV) else { return };
    let parts: Vec<&str> = spec.split(' ').collect();
    let [name, seed, first, end] = parts[..] else { panic!("bad {CHILD_ENV}: {spec:?}") };
    let (seed, first, end): (u64, usize, usize) =
        (seed.parse().unwrap(), first.parse().unwrap(), end.parse().unwrap());
    let target = targets
        .iter()
        .find(|t| t.name() == name)
        .unwrap_or_else(|| panic!("no fuzz target {name:?}"));
    limit_address_space(MEMORY_LIMIT);
    let last_panic = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let hook_store = last_panic.clone();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned());
        let at =
            info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        *hook_store.lock().unwrap_or_else(|e| e.into_inner()) =
            format!("{}{at}", msg.unwrap_or_default());
    }));
    let corpus = target.corpus();
    let mut out = std::io::stdout().lock();
    for i in first..end {
        let input = mutate::input(&corpus, seed, i);
        writeln!(out, "{MARK} start {i}")
            .and_then(|()| out.flush())
            .expect("the driver reads stdout");
        let verdict = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target.run(&input)))
            .unwrap_or_else(|_| {
                Verdict::Panic(last_panic.lock().unwrap_or_else(|e| e.into_inner()).clone())
            });
        let (what, msg) = match &verdict {
            Verdict::Accepted => ("accepted", String::new()),
            Verdict::Rejected(m) => ("rejected", m.clone()),
            Verdict::Wrong(m) => ("wrong", m.clone()),
            Verdict::Panic(m) => ("panic", m.clone()),
        };
        writeln!(out, "{MARK} {what} {i} {}", msg.replace(['\n', '\r'], " "))
            .and_then(|()| out.flush())
            .expect("the driver reads stdout");
    }
    std::process::exit(0);
}

#[cfg(unix)]
fn limit_address_space(bytes: u64) {
    let limit = libc::rlimit { rlim_cur: bytes as libc::rlim_t, rlim_max: bytes as libc::rlim_t };
    // SAFETY: setrlimit reads the struct it is given and changes only this process's limits.
    let rc = unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) };
    assert_eq!(rc, 0, "setrlimit(RLIMIT_AS) failed");
}

#[cfg(not(unix))]
fn limit_address_space(_bytes: u64) {}
