//! The sizes dme accepts. Every size that decides how much the library allocates, from a spec, a
//! file's metadata or a constructor's arguments, is checked against these before anything is
//! allocated; beyond them the result is [`Error::Limit`], naming the size.
//! Memory proportional to data the caller already holds (rows of a batch, say) is not limited.
//!
//! | limit | value | what it bounds |
//! |---|---|---|
//! | [`MAX_WIDTH`] | 65,536 | any width: `input_dim`, phi, flat and head widths, `output_dim` |
//! | [`MAX_PARAMS`] | 16,777,216 | parameters of one network (64 MiB as f32) |
//! | [`MAX_SETS`] | 16,777,216 | sets in one batch |
//! | [`MAX_SET_SLOTS`] | 33,554,432 | sets x width of a batch: a pooling's output (128 MiB, f32) |
//! | [`MAX_ELEMENTS`] | 268,435,456 | values of an array made from sizes (`SetBatch::select`) |
//!
//! The largest uses in this repository stay well inside: the paper-scale swarm config pools
//! 819,200 samples per batch (at most 5 features per set, 4.1 million slots), and 32 point clouds
//! of 4,096 points are 32 sets.
//!
//! ```
//! use dme::{limits, SetBatch};
//! assert!(SetBatch::<f32>::empty(limits::MAX_SETS + 1, 1).is_err());
//! assert!(SetBatch::<f32>::empty(1000, 3).is_ok());
//! ```

use crate::error::{Error, Result};

/// Largest width of any input, layer or output.
pub const MAX_WIDTH: usize = 1 << 16;
/// Most parameters of one network.
pub const MAX_PARAMS: usize = 1 << 24;
/// Most sets in one batch.
pub const MAX_SETS: usize = 1 << 24;
/// Most `n_sets * dim` of one batch.
pub const MAX_SET_SLOTS: usize = 1 << 25;
/// Most values of one array the library sizes from its arguments alone.
pub const MAX_ELEMENTS: usize = 1 << 28;

/// `Err(Error::Limit)` when `value > limit`. `value` is a u128 so that products of sizes can be
/// formed without wrapping.
pub(crate) fn check(
    what: impl FnOnce() -> String,
    value: u128,
    limit: usize,
    name: &'static str,
) -> Result<()> {
    if value > limit as u128 {
        return Err(Error::Limit { what: what(), value, limit, name });
    }
    Ok(())
}

/// Checks a width (an input, a layer, an output).
pub(crate) fn width(what: impl FnOnce() -> String, w: usize) -> Result<()> {
    check(what, w as u128, MAX_WIDTH, "MAX_WIDTH")
}
