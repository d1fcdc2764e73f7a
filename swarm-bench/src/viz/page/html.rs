//! The page: its HTML, styles and script from `assets/`, the scene and each run's packed episode
//! as JSON inline; and [`read_page`], which reads a page back.

use super::codec::{decode, encode, ANGLE_STEP, DISTANCE_STEP, POSITION_STEP};
use super::{metric_name, Episode, PageError, Recorded, RunInfo, Shape};
use super::{MAX_INSPECTED_AGENTS, MAX_PAGE_BYTES};
use crate::sim::scenario::Scenario;
use crate::sim::world::{AGENT_RADIUS, ARENA_HALF};
use base64::Engine;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};

const TEMPLATE: &str = include_str!("assets/viewer.html");
const STYLE: &str = include_str!("assets/viewer.css");
const SCRIPT: &str = include_str!("assets/viewer.js");
const DATA_OPEN: &str = r#"<script id="episode-data" type="application/json">"#;
/// Inflated episode data beyond this is refused when reading a page (a page holds at most
/// [`MAX_PAGE_BYTES`] of deflated data).
const MAX_INFLATED: u64 = 256 << 20;

/// What every run of a page shares: the arena, the bodies' shapes, the steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// The page format (1).
    pub format: u32,
    /// The task (`push`, `assemble`, ...).
    pub task: String,
    /// What the metric plot shows.
    pub metric: String,
    /// Env steps.
    pub steps: usize,
    /// Agents.
    pub agents: usize,
    /// The episode's seed.
    pub seed: u64,
    /// Half the arena's side (m).
    pub arena_half: f32,
    /// A Kilobot's radius (m).
    pub agent_radius: f32,
    /// The sensing range (m), when the scenario has one.
    pub sensing_range: Option<f32>,
    /// The objects, in body order.
    pub objects: Vec<Shape>,
    /// Quantisation steps: position (m), angle (rad), sensed distance (m), share.
    pub quantisation: [f32; 4],
    /// Env steps per second at 1x speed.
    pub steps_per_second: f32,
    /// A notice shown on the page (inspection left out, say).
    pub notice: Option<String>,
}

#[derive(Serialize, Deserialize)]
struct Data {
    scene: Scene,
    runs: Vec<RunInfo>,
}

/// A page read back: the scene and each run with its episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Page {
    /// The scene.
    pub scene: Scene,
    /// The runs, in page order.
    pub runs: Vec<(RunInfo, Episode)>,
}

fn pack(e: &Episode) -> Result<String, PageError> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    z.write_all(&encode(e)?)
        .and_then(|_| z.flush())
        .map_err(|e| PageError::Range(e.to_string()))?;
    let bytes = z.finish().map_err(|e| PageError::Range(e.to_string()))?;
    Ok(base64::engine::general_purpose::STANDARD.encode(bytes))
}

/// The page of `runs` (one, or two to compare; recorded from `scenario` and `seed`).
pub fn page_html(scenario: &Scenario, seed: u64, runs: &[Recorded]) -> Result<String, PageError> {
    let [first, ..] = runs else { return Err(PageError::Runs(0)) };
    if runs.len() > 2 {
        return Err(PageError::Runs(runs.len()));
    }
    let agents = first.episode.agents;
    let notice = (first.episode.inspection.is_none()).then(|| {
        format!(
            "{agents} agents: the page leaves out what each agent sensed (it keeps it for at \
                most {MAX_INSPECTED_AGENTS} agents)"
        )
    });
    let scene = Scene {
        format: 1,
        task: scenario_task(scenario),
        metric: metric_name(scenario.task).into(),
        steps: first.episode.rewards.len(),
        agents,
        seed,
        arena_half: ARENA_HALF,
        agent_radius: AGENT_RADIUS,
        sensing_range: scenario.observe_config()?.sensing.range,
        objects: first.shapes.clone(),
        quantisation: [POSITION_STEP, ANGLE_STEP, DISTANCE_STEP, 1.0 / 255.0],
        steps_per_second: 25.0,
        notice,
    };
    let runs = runs
        .iter()
        .map(|r| Ok(RunInfo { data: pack(&r.episode)?, ..r.info.clone() }))
        .collect::<Result<Vec<_>, PageError>>()?;
    let json = serde_json::to_string(&Data { scene, runs })
        .map_err(|e| PageError::Range(e.to_string()))?
        .replace("</", "<\\/");
    let title = format!("swarm-bench: {} episode, seed {seed}", scenario_task(scenario));
    let html = TEMPLATE
        .replace("{{title}}", &title)
        .replace("{{style}}", STYLE)
        .replace("{{script}}", SCRIPT)
        .replace("{{data}}", &json);
    if html.len() > MAX_PAGE_BYTES {
        return Err(PageError::TooLarge(html.len()));
    }
    Ok(html)
}

fn scenario_task(s: &Scenario) -> String {
    serde_json::to_value(s.task)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Reads a page written by [`page_html`] back: the scene and every run's episode.
pub fn read_page(html: &str) -> Result<Page, PageError> {
    let damaged = |why: &str| PageError::Damaged(why.to_string());
    let start = html.find(DATA_OPEN).ok_or_else(|| damaged("no episode data in the page"))?;
    let json = &html[start + DATA_OPEN.len()..];
    let end = json.find("</script>").ok_or_else(|| damaged("the episode data is not closed"))?;
    let data: Data =
        serde_json::from_str(&json[..end]).map_err(|e| PageError::Damaged(e.to_string()))?;
    let mut runs = Vec::with_capacity(data.runs.len());
    for run in data.runs {
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&run.data)
            .map_err(|e| PageError::Damaged(format!("episode data: {e}")))?;
        let mut raw = Vec::new();
        flate2::read::ZlibDecoder::new(&bytes[..])
            .take(MAX_INFLATED + 1)
            .read_to_end(&mut raw)
            .map_err(|e| PageError::Damaged(format!("episode data: {e}")))?;
        if raw.len() as u64 > MAX_INFLATED {
            return Err(damaged("the episode data inflates beyond 256 MiB"));
        }
        let episode = decode(&raw)?;
        runs.push((run, episode));
    }
    Ok(Page { scene: data.scene, runs })
}
