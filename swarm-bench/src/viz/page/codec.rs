//! The episode's binary form inside the page: fixed-point numbers, little-endian, zlib-deflated
//! and base64-encoded into the page's JSON. Layout (counts from the header):
//!
//! - header: `b"SBEP"`, version `u8`, steps `T: u32`, agents `N: u16`, objects `M: u16`, flags
//!   `u8` (bit 0: inspection), shares per element of the agent and the object set (`u8` each);
//! - poses, `T + 1` frames of `N + M` bodies (agents first), each `x, y, theta` as `u16`:
//!   frame 0 as is, later frames as the wrapping difference to the frame before (it deflates
//!   well); `x, y` in steps of [`POSITION_STEP`] from `-POSITION_RANGE`, `theta` in steps of
//!   [`ANGLE_STEP`] from 0;
//! - `T` rewards and `T + 1` metrics as `f32`;
//! - with inspection: `T x N` actions (two `f32`); then, per step, agent and set (agents,
//!   objects), the count of sensed elements `u16`; then plane after plane over all those
//!   elements in that order: the body `u16`, the sensed distance `u16` in steps of
//!   [`DISTANCE_STEP`], the sensed bearing `u16` in steps of [`ANGLE_STEP`] (`0xFFFF`: not
//!   sensed) and the shares of its set's poolings, one `u8` each in steps of 1/255.

use super::{Episode, Inspection, PageError, Sensed, View};
use crate::sim::scenario::{MAX_AGENTS, MAX_EPISODE_LENGTH, MAX_OBJECTS};
use crate::sim::world::Pose;
use std::f32::consts::TAU;

const MAGIC: &[u8; 4] = b"SBEP";
const VERSION: u8 = 1;
/// Positions are stored in `[-POSITION_RANGE, POSITION_RANGE]` m (the arena is ±0.5 m).
pub const POSITION_RANGE: f32 = 0.6;
/// The step of a stored position (m): 18 µm.
pub const POSITION_STEP: f32 = 2.0 * POSITION_RANGE / 65535.0;
/// The step of a stored angle (rad).
pub const ANGLE_STEP: f32 = TAU / 65536.0;
/// Sensed distances are stored in `[0, DISTANCE_RANGE]` m.
pub const DISTANCE_RANGE: f32 = 4.0;
/// The step of a stored sensed distance (m).
pub const DISTANCE_STEP: f32 = DISTANCE_RANGE / 65535.0;
const NO_BEARING: u16 = u16::MAX;

fn fixed(what: &str, v: f32, lo: f32, step: f32, max: u16) -> Result<u16, PageError> {
    let q = ((v - lo) / step).round();
    if !(q >= 0.0 && q <= max as f32) {
        return Err(PageError::Range(format!(
            "{what} {v} is outside [{lo}, {}]",
            lo + step * max as f32
        )));
    }
    Ok(q as u16)
}

fn angle(v: f32) -> Result<u16, PageError> {
    if !v.is_finite() {
        return Err(PageError::Range(format!("angle {v}")));
    }
    Ok(((v.rem_euclid(TAU) / ANGLE_STEP).round() as u32 % 65536) as u16)
}

/// The binary form of `e` (see the module docs).
pub fn encode(e: &Episode) -> Result<Vec<u8>, PageError> {
    let (n, m, t) = (e.agents, e.objects, e.rewards.len());
    let mut b = Vec::with_capacity((t + 1) * (n + m) * 6 + 8 * t + 16);
    b.extend_from_slice(MAGIC);
    b.push(VERSION);
    b.extend_from_slice(&(t as u32).to_le_bytes());
    b.extend_from_slice(&(n as u16).to_le_bytes());
    b.extend_from_slice(&(m as u16).to_le_bytes());
    let shares = e.inspection.as_ref().map_or([0, 0], |i| i.shares);
    b.push(u8::from(e.inspection.is_some()));
    b.extend_from_slice(&[shares[0] as u8, shares[1] as u8]);
    let mut last = vec![[0u16; 3]; n + m];
    for frame in &e.frames {
        for (p, prev) in frame.iter().zip(&mut last) {
            let q = [
                fixed("x", p.x, -POSITION_RANGE, POSITION_STEP, u16::MAX)?,
                fixed("y", p.y, -POSITION_RANGE, POSITION_STEP, u16::MAX)?,
                angle(p.theta)?,
            ];
            for (v, old) in q.iter().zip(prev.iter_mut()) {
                b.extend_from_slice(&v.wrapping_sub(*old).to_le_bytes());
                *old = *v;
            }
        }
    }
    for v in e.rewards.iter().chain(&e.metric) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    if let Some(ins) = &e.inspection {
        for a in &ins.actions {
            b.extend_from_slice(&a[0].to_le_bytes());
            b.extend_from_slice(&a[1].to_le_bytes());
        }
        // plane by plane: a body's index repeats from step to step, and deflate finds it
        let elements = || ins.views.iter().flat_map(|v| v.sets.iter().zip(ins.shares));
        for (set, _) in elements() {
            b.extend_from_slice(&(set.len() as u16).to_le_bytes());
        }
        for (set, _) in elements() {
            set.iter().for_each(|s| b.extend_from_slice(&(s.body as u16).to_le_bytes()));
        }
        for (set, _) in elements() {
            for s in set {
                let r = fixed("sensed distance", s.distance, 0.0, DISTANCE_STEP, u16::MAX)?;
                b.extend_from_slice(&r.to_le_bytes());
            }
        }
        for (set, _) in elements() {
            for s in set {
                let a = match s.bearing {
                    Some(a) => angle(a)?.min(NO_BEARING - 1),
                    None => NO_BEARING,
                };
                b.extend_from_slice(&a.to_le_bytes());
            }
        }
        for (set, k) in elements() {
            for s in set {
                for k in 0..k {
                    let v = s.shares.get(k).copied().unwrap_or(0.0);
                    b.push(fixed("share", v, 0.0, 1.0 / 255.0, 255)? as u8);
                }
            }
        }
    }
    Ok(b)
}

struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const K: usize>(&mut self) -> Result<[u8; K], PageError> {
        if self.0.len() < K {
            return Err(PageError::Damaged("the episode data ends early".into()));
        }
        let (head, rest) = self.0.split_at(K);
        self.0 = rest;
        Ok(head.try_into().expect("K bytes"))
    }
    fn u8(&mut self) -> Result<u8, PageError> {
        Ok(self.take::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16, PageError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f32, PageError> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    /// Fails before a count of `items` of `size` bytes could be allocated beyond the data.
    fn expect(&self, items: usize, size: usize) -> Result<(), PageError> {
        match items.checked_mul(size) {
            Some(b) if b <= self.0.len() => Ok(()),
            _ => Err(PageError::Damaged(format!("{items} items do not fit in the data left"))),
        }
    }
}

/// Reads [`encode`]'s output back (positions and angles to their quantisation); damaged or
/// truncated data is an error, never a panic or an allocation beyond the data's size.
pub fn decode(bytes: &[u8]) -> Result<Episode, PageError> {
    let mut r = Reader(bytes);
    if &r.take::<4>()? != MAGIC {
        return Err(PageError::Damaged("not episode data (no SBEP header)".into()));
    }
    let version = r.u8()?;
    if version != VERSION {
        return Err(PageError::Damaged(format!("episode data version {version}, expected 1")));
    }
    let t = u32::from_le_bytes(r.take()?) as usize;
    let (n, m) = (r.u16()? as usize, r.u16()? as usize);
    if t > MAX_EPISODE_LENGTH || n > MAX_AGENTS || m > MAX_OBJECTS {
        return Err(PageError::Damaged(format!("{t} steps, {n} agents, {m} objects")));
    }
    let flags = r.u8()?;
    let shares = [r.u8()? as usize, r.u8()? as usize];
    r.expect((t + 1) * (n + m), 6)?;
    let mut frames = Vec::with_capacity(t + 1);
    let mut last = vec![[0u16; 3]; n + m];
    for _ in 0..=t {
        let mut frame = Vec::with_capacity(n + m);
        for q in &mut last {
            for v in q.iter_mut() {
                *v = v.wrapping_add(r.u16()?);
            }
            frame.push(Pose {
                x: -POSITION_RANGE + q[0] as f32 * POSITION_STEP,
                y: -POSITION_RANGE + q[1] as f32 * POSITION_STEP,
                theta: q[2] as f32 * ANGLE_STEP,
            });
        }
        frames.push(frame);
    }
    r.expect(2 * t + 1, 4)?;
    let rewards = (0..t).map(|_| r.f32()).collect::<Result<Vec<_>, _>>()?;
    let metric = (0..=t).map(|_| r.f32()).collect::<Result<Vec<_>, _>>()?;
    let inspection = if flags & 1 == 1 {
        r.expect(t * n, 8)?;
        let actions =
            (0..t * n).map(|_| Ok([r.f32()?, r.f32()?])).collect::<Result<_, PageError>>()?;
        r.expect(t * n * 2, 2)?;
        let counts =
            (0..t * n * 2).map(|_| Ok(r.u16()? as usize)).collect::<Result<Vec<_>, PageError>>()?;
        if let Some(c) = counts.iter().find(|&&c| c > n + m) {
            return Err(PageError::Damaged(format!("a set of {c} sensed bodies")));
        }
        let total: usize = counts.iter().sum();
        let share_bytes: usize = counts.iter().enumerate().map(|(i, c)| c * shares[i % 2]).sum();
        r.expect(total * 6 + share_bytes, 1)?;
        let mut views: Vec<View> = (0..t * n).map(|_| View::default()).collect();
        let slots = || (0..t * n * 2).map(|i| (i / 2, i % 2));
        for ((v, s), &c) in slots().zip(&counts) {
            for _ in 0..c {
                let body = r.u16()? as u32;
                let sensed = Sensed { body, distance: 0.0, bearing: None, shares: Vec::new() };
                views[v].sets[s].push(sensed);
            }
        }
        for (v, s) in slots() {
            for e in &mut views[v].sets[s] {
                e.distance = r.u16()? as f32 * DISTANCE_STEP;
            }
        }
        for (v, s) in slots() {
            for e in &mut views[v].sets[s] {
                let a = r.u16()?;
                e.bearing = (a != NO_BEARING).then_some(a as f32 * ANGLE_STEP);
            }
        }
        for (v, s) in slots() {
            for e in &mut views[v].sets[s] {
                e.shares =
                    (0..shares[s])
                        .map(|_| Ok(r.u8()? as f32 / 255.0))
                        .collect::<Result<_, PageError>>()?;
            }
        }
        Some(Inspection { actions, views, shares })
    } else {
        None
    };
    if !r.0.is_empty() {
        return Err(PageError::Damaged(format!("{} bytes after the episode data", r.0.len())));
    }
    Ok(Episode { agents: n, objects: m, frames, rewards, metric, inspection })
}
