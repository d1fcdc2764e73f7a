//! An episode as one self-contained HTML page to play, scrub and inspect in a browser (the
//! `render --format html` command): the arena, the bodies and, on request, trails; the reward
//! and the task's metric per step; and for a clicked agent what it sensed and how much of each
//! pooled feature each sensed body decided ([`dme::shares`]). The script, styles and data are
//! inline: no network, no server.
//!
//! The data flows as the files read: `record.rs` plays the episode and keeps what the page
//! shows ([`Episode`]); `codec.rs` packs it into fixed-point binary; `html.rs` writes the page
//! (and reads one back: [`read_page`]); `assets/` holds the page's HTML, script and styles.
//!
//! ```
//! use swarm_bench::sim::scenario::Scenario;
//! use swarm_bench::sim::scripted::ScriptedPolicy;
//! use swarm_bench::viz::{page, render::Actor};
//! let s = Scenario::from_toml("task = \"assemble\"\nepisode_length = 20\n[agents]\ncount = 3\n")?;
//! let run = page::record(&s, Actor::Scripted(ScriptedPolicy::Random), 7, 20, "random")?;
//! let html = page::page_html(&s, 7, &[run])?;
//! let back = page::read_page(&html)?;
//! assert_eq!(back.runs[0].1.frames.len(), 21);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod codec;
mod html;
mod record;

pub use codec::{decode, encode, ANGLE_STEP, DISTANCE_STEP, POSITION_RANGE, POSITION_STEP};
pub use html::{page_html, read_page, Page, Scene};
pub use record::{record, same_scenario, Recorded};

use crate::sim::world::Pose;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The most agents whose inspection data (sensing, actions, shares) a page carries: above it
/// the page plays the episode and says that inspection is left out. 32 agents sensing each
/// other over 512 steps are about 3 MB.
pub const MAX_INSPECTED_AGENTS: usize = 32;
/// The largest page written (bytes): an episode beyond it is refused (shorten it with
/// `--steps`). A 512-agent episode of 512 steps is about 1.2 MB.
pub const MAX_PAGE_BYTES: usize = 8 << 20;

/// Errors while recording or writing a page.
#[derive(Debug, Error)]
pub enum PageError {
    /// An episode of zero steps has nothing to play.
    #[error("an episode page needs at least 1 step (got 0)")]
    NoSteps,
    /// A page plays one run, or two side by side.
    #[error("a page shows one run, or two to compare (got {0})")]
    Runs(usize),
    /// A value outside what the page's fixed-point numbers hold.
    #[error("cannot store in the page: {0}")]
    Range(String),
    /// Page data that does not decode (a damaged or foreign file).
    #[error("damaged episode page: {0}")]
    Damaged(String),
    /// The page would exceed [`MAX_PAGE_BYTES`].
    #[error("the page would be {0} bytes, more than the 8 MiB limit: render fewer steps")]
    TooLarge(usize),
    /// Two runs compared on one page whose scenarios differ.
    #[error("the runs' scenarios differ at `{0}`: a page compares runs on the same episode")]
    Scenarios(String),
    /// From the simulator.
    #[error(transparent)]
    Env(#[from] crate::sim::env::EnvError),
    /// From the scenario.
    #[error(transparent)]
    Scenario(#[from] crate::sim::error::ScenarioError),
    /// The policy could not act.
    #[error("the policy failed: {0}")]
    Policy(String),
}

/// One run's episode as the page holds it.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Agents.
    pub agents: usize,
    /// Objects.
    pub objects: usize,
    /// `steps + 1` frames of every body's pose, agents first: before the first step and after
    /// each.
    pub frames: Vec<Vec<Pose>>,
    /// Each step's reward.
    pub rewards: Vec<f32>,
    /// The task's metric at each frame ([`metric_name`]).
    pub metric: Vec<f32>,
    /// What each agent sensed and did, for at most [`MAX_INSPECTED_AGENTS`] agents.
    pub inspection: Option<Inspection>,
}

/// What every agent sensed and did at every step.
#[derive(Clone, Debug, PartialEq)]
pub struct Inspection {
    /// `steps x agents` actions (as the policy gave them, before the env clips them).
    pub actions: Vec<[f32; 2]>,
    /// `steps x agents` views: what agent `i` acted on at step `t` is `views[t * agents + i]`.
    pub views: Vec<View>,
    /// How many shares each element of the agent and of the object set carries (its set's
    /// poolings; 0 where the policy does not pool that set).
    pub shares: [usize; 2],
}

/// What one agent sensed at one step: its agent set and its object set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct View {
    /// `[agents, objects]`.
    pub sets: [Vec<Sensed>; 2],
}

/// One sensed body: which it is, where it was sensed, and the share of each pooling.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensed {
    /// The agent or object index.
    pub body: u32,
    /// The sensed distance (m), with the sensing's noise.
    pub distance: f32,
    /// The sensed bearing in the agent's frame (rad), `None` where the row holds no bearing
    /// (an agent row in the Kilobot sensing mode).
    pub bearing: Option<f32>,
    /// The share of each of its set's poolings ([`dme::shares`]).
    pub shares: Vec<f32>,
}

/// An object's type and outline (convex polygons in its frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    /// The type (colour).
    pub kind: u8,
    /// [`ObjectShape::outline`](crate::sim::world::ObjectShape::outline).
    pub outline: Vec<Vec<[f32; 2]>>,
}

/// One run of a page.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Its label (the run folder, the policy).
    pub label: String,
    /// The agent and object sets with the poolings the policy applies to each (none for an MLP
    /// or a scripted policy); empty without inspection.
    pub sets: Vec<SetInfo>,
    /// The packed episode ([`encode`], deflated, base64); empty until the page is written.
    pub data: String,
}

/// A set the policy observes and the poolings it applies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetInfo {
    /// `agents` or `objects`.
    pub name: String,
    /// Pooling names in the policy's order (`mean`, `max`, `softmax`, `sum`, `min`).
    pub poolings: Vec<String>,
}

/// The name of the metric a task's page plots.
pub fn metric_name(task: crate::sim::task::Task) -> &'static str {
    use crate::sim::task::Task;
    match task {
        Task::Assemble => "mean pair distance (m)",
        Task::Push => "displacement of the objects (m)",
        Task::Segregate => "within-group spread (m)",
        Task::MoveToCenter => "mean distance to the centre (m)",
    }
}
