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
use crate::sim::world::{World, AGENT_RADIUS, ARENA_HALF};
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
    fn fill(&mut self, cx: f32, cy: f32, reach: f32, colour: u8, inside: impl Fn(f32, f32) -> bool) {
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
    let mut enc = gif::Encoder::new(file, size as u16, size as u16, &palette).map_err(|e| io_err(gif_path, e))?;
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
    Ok(RenderSummary { frames, total_reward: total })
}
