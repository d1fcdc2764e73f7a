//! Fuzz suites on stable Rust: for every parser and loader of the project, a seeded mutation
//! loop that asserts "an error or a valid result, never a panic, abort, hang or unbounded
//! allocation". The inputs run in child processes under a 1 GiB address-space limit and a 10 s
//! timeout per input ([`driver`]); `cargo test` runs each target at its CI budget
//! (`fuzz/tests/fuzz.rs`) and `cargo run --release --bin fuzz -- --target T --inputs N` runs a
//! long campaign.
//!
//! A target turns bytes into a call of the public API and judges the result: [`Verdict::Rejected`]
//! (a typed error) and [`Verdict::Accepted`] are both fine; [`Verdict::Wrong`] is an `Ok` that
//! breaks a promise (a non-finite output, a file that does not load back). A panic, an abort or a
//! hang is a finding too. The seed corpus holds valid inputs and the repro of every defect found
//! so far, run unchanged before the mutants.

pub mod driver;
pub mod mutate;
pub mod targets;

pub use driver::{child_main, run_campaign, Campaign};

/// What one input did.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// A valid result, checked.
    Accepted,
    /// A typed error (its message).
    Rejected(String),
    /// `Ok`, but a promise of the API is broken (what).
    Wrong(String),
    /// The input panicked (the message and where).
    Panic(String),
}

/// One fuzz target: a corpus and a judge.
pub trait Target: Sync {
    /// Its name on the command line.
    fn name(&self) -> &'static str;
    /// Valid inputs and known repros, as bytes.
    fn corpus(&self) -> Vec<Vec<u8>>;
    /// Runs one input.
    fn run(&self, input: &[u8]) -> Verdict;
}

/// How a finding showed itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum FindingKind {
    /// A panic caught in the child.
    Panic,
    /// The child died: an abort (for example an allocation beyond the limit) or a signal.
    Abort,
    /// No result within the timeout.
    Timeout,
    /// An `Ok` that breaks a promise.
    Wrong,
}

/// An input that did not end in an error or a valid result.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    /// The input's number (rebuild it with [`mutate::input`]).
    pub index: usize,
    /// How it showed.
    pub kind: FindingKind,
    /// The message: the panic, the exit status and the end of stderr, or the broken promise.
    pub message: String,
}

/// The outcome of a campaign.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    /// The target.
    pub target: String,
    /// Inputs run.
    pub inputs: usize,
    /// Ended in a valid result.
    pub accepted: usize,
    /// Ended in a typed error.
    pub rejected: usize,
    /// Everything else.
    pub findings: Vec<Finding>,
    /// Child processes started (one more after every abort or timeout).
    pub children: usize,
    /// Wall time.
    pub seconds: f64,
}

impl Report {
    fn record(&mut self, index: usize, verdict: Verdict) {
        match verdict {
            Verdict::Accepted => self.accepted += 1,
            Verdict::Rejected(_) => self.rejected += 1,
            Verdict::Wrong(message) => {
                self.findings.push(Finding { index, kind: FindingKind::Wrong, message })
            }
            Verdict::Panic(message) => {
                self.findings.push(Finding { index, kind: FindingKind::Panic, message })
            }
        }
    }

    /// The findings grouped by kind and message with its numbers blanked (one line per distinct
    /// defect, with how many inputs showed it and the first of them).
    pub fn distinct(&self) -> Vec<(FindingKind, String, usize, usize)> {
        let mut groups: std::collections::BTreeMap<(FindingKind, String), (usize, usize, String)> =
            Default::default();
        for f in &self.findings {
            // every run of digits one '#': sizes and indices vary, the defect does not
            let mut key = String::new();
            for c in f.message.chars() {
                let digit = c.is_ascii_digit();
                if !(digit && key.ends_with('#')) {
                    key.push(if digit { '#' } else { c });
                }
            }
            let e = groups.entry((f.kind, key)).or_insert((0, f.index, f.message.clone()));
            e.0 += 1;
        }
        groups.into_iter().map(|((kind, _), (n, first, msg))| (kind, msg, n, first)).collect()
    }

    /// A few lines for people.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{}: {} inputs in {:.1} s ({} children): {} accepted, {} rejected, {} findings",
            self.target,
            self.inputs,
            self.seconds,
            self.children,
            self.accepted,
            self.rejected,
            self.findings.len()
        );
        for (kind, msg, n, first) in self.distinct() {
            let msg: String = msg.chars().take(240).collect();
            s += &format!("\n  {kind:?} x{n} (first: input {first}): {msg}");
        }
        s
    }
}
