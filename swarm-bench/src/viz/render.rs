//! Headless drawing of world states in the style of the paper's Figs. 6, 7 and 10: the arena,
//! objects coloured by type, kilobots with a heading mark; episodes as animated GIFs and PNG
//! frames. A policy hook decides the actions, so trained policies render the same way.
//!
//! ```
//! use swarm_bench::{sim::env::Env, sim::scenario::Scenario, viz::render};
//! let s = Scenario::from_toml("task = \"push\"\n[agents]\ncount = 3\n")?;
//! let env = Env::new(&s, 0)?;
//! let frame = render::draw(env.world(), 120);
//! assert_eq!(frame.len(), 120 * 120);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::sim::env::{Env, EnvError};
use crate::sim::scenario::Scenario;
use crate::sim::scripted::{policy_rng, ScriptedPolicy};
use crate::sim::world::{World, AGENT_RADIUS, ARENA_HALF};
use crate::train::SwarmActor;
use std::path::Path;
use thiserror::Error;

/// Palette entries (r, g, b) of the indexed frames.
pub const PALETTE: [[u8; 3]; 8] = [
    [246, 244, 238], // 0 table
    [60, 60, 60],    // 1 walls
    [150, 160, 175], // 2 kilobot
    [20, 20, 20],    // 3 heading mark
    [222, 110, 60],  // 4 object type 0
    [70, 120, 200],  // 5 object type 1
    [90, 170, 90],   // 6 object type 2
    [160, 100, 180], // 7 object type 3
];

/// Palette index of the table.
pub const TABLE: u8 = 0;
/// Palette index of a kilobot's body.
pub const KILOBOT: u8 = 2;
/// Palette index of a kilobot's heading mark.
pub const HEADING: u8 = 3;
/// Palette index of objects of type `k`.
pub fn object_colour(kind: u8) -> u8 {
    4 + kind % 4
}

/// Errors while rendering.
#[derive(Debug, Error)]
pub enum RenderError {
    /// From the env (bad actions from the policy).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// File output.
    #[error("cannot write {path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// A size outside the supported range.
    #[error("image size {0} must be in 16..=2048 pixels")]
    Size(usize),
    /// The trained policy could not act (the episode was rendered to its end with the agents
    /// standing still from there on).
    #[error("the policy failed: {0}")]
    Policy(String),
}

struct Canvas {
    size: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn to_px(&self, x: f32, y: f32) -> (f32, f32) {
        let s = self.size as f32;
        ((x + ARENA_HALF) / (2.0 * ARENA_HALF) * s, (ARENA_HALF - y) / (2.0 * ARENA_HALF) * s)
    }
    /// Paints every pixel whose centre `(x, y)` in world coordinates passes `inside`, within
    /// a world-space radius `reach` of `(cx, cy)`.
    fn fill(
        &mut self,
        cx: f32,
        cy: f32,
        reach: f32,
        colour: u8,
        inside: impl Fn(f32, f32) -> bool,
    ) {
        let s = self.size as f32;
        let m = 2.0 * ARENA_HALF / s; // metres per pixel
        let (px, py) = self.to_px(cx, cy);
        let r = reach / m + 1.0;
        let (c0, c1) = (((px - r).floor().max(0.0)) as usize, ((px + r).ceil().min(s)) as usize);
        let (r0, r1) = (((py - r).floor().max(0.0)) as usize, ((py + r).ceil().min(s)) as usize);
        for row in r0..r1 {
            for col in c0..c1 {
                let x = (col as f32 + 0.5) * m - ARENA_HALF;
                let y = ARENA_HALF - (row as f32 + 0.5) * m;
                if inside(x, y) {
                    self.px[row * self.size + col] = colour;
                }
            }
        }
    }
}

/// Draws a world state as `size x size` palette indices (see [`PALETTE`]), row-major, top row
/// first (y up).
pub fn draw(world: &World, size: usize) -> Vec<u8> {
    let mut c = Canvas { size, px: vec![TABLE; size * size] };
    for o in world.objects() {
        let (x0, y0, th) = (o.pose.x, o.pose.y, o.pose.theta);
        let (co, si) = (th.cos(), th.sin());
        let colour = object_colour(o.spec.kind);
        let shape = o.spec.shape;
        c.fill(x0, y0, shape.reach(), colour, |x, y| {
            let (dx, dy) = (x - x0, y - y0);
            shape.contains(dx * co + dy * si, -dx * si + dy * co)
        });
    }
    for a in world.agents() {
        let (x0, y0, th) = (a.pose.x, a.pose.y, a.pose.theta);
        let (co, si) = (th.cos(), th.sin());
        let r = AGENT_RADIUS;
        c.fill(x0, y0, r, KILOBOT, |x, y| (x - x0).powi(2) + (y - y0).powi(2) <= r * r);
        // heading mark: a bar from the centre to the front
        c.fill(x0, y0, r, HEADING, |x, y| {
            let (dx, dy) = (x - x0, y - y0);
            let (u, v) = (dx * co + dy * si, -dx * si + dy * co);
            (0.0..=0.95 * r).contains(&u) && v.abs() <= 0.22 * r
        });
    }
    // walls: a 2-pixel frame
    let n = size;
    for i in 0..n {
        for t in 0..2.min(n) {
            c.px[t * n + i] = 1;
            c.px[(n - 1 - t) * n + i] = 1;
            c.px[i * n + t] = 1;
            c.px[i * n + n - 1 - t] = 1;
        }
    }
    c.px
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> RenderError {
    RenderError::Io { path: path.display().to_string(), reason: e.to_string() }
}

/// Writes one frame as an indexed PNG.
pub fn write_png(path: &Path, pixels: &[u8], size: usize) -> Result<(), RenderError> {
    let mut file = crate::store::AtomicFile::create(path).map_err(|e| io_err(path, e))?;
    let mut enc = png::Encoder::new(&mut file, size as u32, size as u32);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(PALETTE.concat());
    let mut w = enc.write_header().map_err(|e| io_err(path, e))?;
    w.write_image_data(pixels).map_err(|e| io_err(path, e))?;
    w.finish().map_err(|e| io_err(path, e))?;
    file.commit().map_err(|e| io_err(path, e))
}

/// What [`render_episode`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSummary {
    /// Env steps run.
    pub steps: usize,
    /// Frames written.
    pub frames: usize,
    /// Sum of the rewards over the rendered steps.
    pub total_reward: f64,
}

/// Runs `steps` env steps with `policy` choosing each step's actions, drawing a frame before
/// the first step and after every `every`-th, into an animated GIF (and, with `frames_dir`,
/// numbered PNGs). `delay_cs` is the GIF frame time in hundredths of a second.
#[allow(clippy::too_many_arguments, reason = "one argument per rendering option")]
pub fn render_episode(
    env: &mut Env,
    policy: &mut dyn FnMut(&Env) -> Vec<[f32; 2]>,
    steps: usize,
    every: usize,
    size: usize,
    delay_cs: u16,
    gif_path: &Path,
    frames_dir: Option<&Path>,
) -> Result<RenderSummary, RenderError> {
    if !(16..=2048).contains(&size) {
        return Err(RenderError::Size(size));
    }
    let file = crate::store::AtomicFile::create(gif_path).map_err(|e| io_err(gif_path, e))?;
    let palette = PALETTE.concat();
    let mut enc = gif::Encoder::new(file, size as u16, size as u16, &palette)
        .map_err(|e| io_err(gif_path, e))?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(|e| io_err(gif_path, e))?;
    if let Some(d) = frames_dir {
        std::fs::create_dir_all(d).map_err(|e| io_err(d, e))?;
    }
    let every = every.max(1);
    let mut frames = 0;
    let mut total = 0.0f64;
    let mut emit = |world: &World, frames: &mut usize| -> Result<(), RenderError> {
        let px = draw(world, size);
        let mut f = gif::Frame::from_indexed_pixels(size as u16, size as u16, px.clone(), None);
        f.delay = delay_cs;
        enc.write_frame(&f).map_err(|e| io_err(gif_path, e))?;
        if let Some(d) = frames_dir {
            write_png(&d.join(format!("frame_{:05}.png", *frames)), &px, size)?;
        }
        *frames += 1;
        Ok(())
    };
    emit(env.world(), &mut frames)?;
    for t in 0..steps {
        let actions = policy(env);
        let out = env.step(&actions)?;
        total += out.reward as f64;
        if (t + 1) % every == 0 {
            emit(env.world(), &mut frames)?;
        }
    }
    let file = enc.into_inner().map_err(|e| io_err(gif_path, e))?;
    file.commit().map_err(|e| io_err(gif_path, e))?;
    Ok(RenderSummary { steps, frames, total_reward: total })
}

/// Who acts in a rendered episode.
pub enum Actor {
    /// A trained run's policy, its mean action ([`SwarmActor`]).
    Trained(Box<SwarmActor>),
    /// A scripted policy; random actions are drawn from the episode's seed.
    Scripted(ScriptedPolicy),
}

/// How [`render_scenario`] renders an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeOptions {
    /// Env steps. Default: one episode of the scenario.
    pub steps: Option<usize>,
    /// A frame every this many env steps. Default 4.
    pub every: usize,
    /// Image side in pixels (16 to 2048). Default 400.
    pub size: usize,
    /// Seed of the env and of the random policy. Default: the scenario's seed.
    pub seed: Option<u64>,
}

impl Default for EpisodeOptions {
    fn default() -> Self {
        EpisodeOptions { steps: None, every: 4, size: 400, seed: None }
    }
}

/// An episode of `scenario` with `actor` acting, as an animated GIF at `gif_path` (and numbered
/// PNG frames in `frames_dir`), 8 hundredths of a second per frame.
pub fn render_scenario(
    scenario: &Scenario,
    actor: Actor,
    o: &EpisodeOptions,
    gif_path: &Path,
    frames_dir: Option<&Path>,
) -> Result<RenderSummary, RenderError> {
    let seed = o.seed.unwrap_or(scenario.seed);
    let steps = o.steps.unwrap_or(scenario.episode_length);
    let mut env = Env::new(scenario, seed)?;
    let mut rng = policy_rng(seed);
    let mut actor = actor;
    let mut failure = None;
    let mut hook = |e: &Env| -> Vec<[f32; 2]> {
        let n = e.world().agents().len();
        let mut a = Vec::new();
        match &mut actor {
            Actor::Trained(trained) => match trained.act(e.world()) {
                Ok(x) => a = x,
                Err(err) => {
                    failure.get_or_insert(err.to_string());
                    a.resize(n, [0.0, 0.0]);
                }
            },
            Actor::Scripted(scripted) => scripted.actions(n, &mut rng, &mut a),
        }
        a
    };
    let summary =
        render_episode(&mut env, &mut hook, steps, o.every, o.size, 8, gif_path, frames_dir)?;
    match failure {
        Some(f) => Err(RenderError::Policy(f)),
        None => Ok(summary),
    }
}
