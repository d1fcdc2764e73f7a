//! What a forward pass records per tile ([`Tape`]), the recycler that reuses those buffers, the
//! per-thread scratch of the backward and tangent passes, and the inference [`Workspace`].

use super::input::NetworkInput;
use crate::scalar::Scalar;
use ndarray::{Array2, ArrayView2};

/// Activations of one tile, recorded by the forward pass.
#[derive(Clone, Debug, Default)]
pub(super) struct TileTape<F> {
    pub(super) s0: usize,
    pub(super) s1: usize,
    /// Per set input, per phi layer: the layer's output rows.
    pub(super) branch: Vec<Vec<Vec<F>>>,
    /// Per set input: softmax weights (empty without softmax).
    pub(super) weights: Vec<Vec<F>>,
    pub(super) flat: Vec<Vec<F>>,
    pub(super) concat: Vec<F>,
    pub(super) head: Vec<Vec<F>>,
    /// The poolings' f64 sums ([`crate::sum`]).
    pub(super) scratch: Vec<f64>,
}

/// Per-group temporaries of the backward and tangent passes, recycled between calls (their
/// buffers hold a tile's rows, and fresh ones cost page faults on every call).
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch<F> {
    /// One tile's parameter gradient, and (for a group of several tiles) their f64 sum.
    pub(super) grad: Vec<F>,
    pub(super) sum: Vec<f64>,
    pub(super) a: Vec<F>,
    pub(super) b: Vec<F>,
    pub(super) dcat: Vec<F>,
    pub(super) small: Vec<F>,
    /// Per set input, the backward pass's two buffers of its rows.
    pub(super) sets: Vec<(Vec<F>, Vec<F>)>,
    /// f64 sums of the bias, temperature and pooled-tangent columns ([`crate::sum`]).
    pub(super) acc: Vec<f64>,
    pub(super) dbeta: Vec<f64>,
}

/// The record of a forward pass, needed by [`SetNetwork::vjp`](crate::SetNetwork::vjp) and
/// [`SetNetwork::jvp`](crate::SetNetwork::jvp). It
/// borrows the input, and it is rejected once the network's parameters change.
#[derive(Debug)]
pub struct Tape<'a, F> {
    pub(super) stamp: u64,
    pub(super) recycle: Recycler<F>,
    pub(super) input: &'a NetworkInput<F>,
    pub(super) tiles: Vec<TileTape<F>>,
    pub(super) output: Array2<F>,
}

impl<F> Drop for Tape<'_, F> {
    fn drop(&mut self) {
        // hand the tile buffers back, so the next forward pass reuses their allocations
        if let Ok(mut pool) = self.recycle.0.lock() {
            self.tiles.truncate(MAX_RECYCLED_TILES.saturating_sub(pool.len()));
            pool.append(&mut self.tiles);
        }
    }
}

/// Tile buffers of dropped tapes and the scratch of finished passes, shared by a network (and
/// its clones) and its tapes.
#[derive(Debug)]
pub(super) struct Recycler<F>(
    pub(super) std::sync::Arc<std::sync::Mutex<Vec<TileTape<F>>>>,
    std::sync::Arc<std::sync::Mutex<Vec<Scratch<F>>>>,
);

impl<F> Clone for Recycler<F> {
    fn clone(&self) -> Self {
        Recycler(self.0.clone(), self.1.clone())
    }
}
impl<F> Default for Recycler<F> {
    fn default() -> Self {
        Recycler(Default::default(), Default::default())
    }
}

/// At most this many scratch sets wait for reuse (one per group of a pass: dme runs at most
/// 16 groups, and a few passes may run at once).
const MAX_RECYCLED_SCRATCH: usize = 64;

impl<F> Recycler<F> {
    /// A scratch set of an earlier pass, or a new one.
    pub(super) fn scratch(&self) -> Scratch<F>
    where
        F: Default,
    {
        self.1.lock().ok().and_then(|mut p| p.pop()).unwrap_or_default()
    }
    /// Hands scratch sets back for the next pass.
    pub(super) fn give_back(&self, done: impl IntoIterator<Item = Scratch<F>>) {
        if let Ok(mut pool) = self.1.lock() {
            for s in done {
                if pool.len() >= MAX_RECYCLED_SCRATCH {
                    break;
                }
                pool.push(s);
            }
        }
    }
}

/// At most this many tiles wait for reuse (bounds the memory a network keeps).
pub(super) const MAX_RECYCLED_TILES: usize = 4096;

impl<F: Scalar> Tape<'_, F> {
    /// The network's output `[batch, output_dim]`.
    pub fn output(&self) -> ArrayView2<'_, F> {
        self.output.view()
    }
}

/// A reusable buffer for [`SetNetwork::forward_with`](crate::SetNetwork::forward_with): after the
/// first call with a given
/// batch shape, later calls allocate nothing in dme.
///
/// [`Workspace::new`] runs products of up to 256 rows in dme's own kernel and larger ones in
/// `gemm`, which is faster there but allocates its packing buffers on every call;
/// [`Workspace::allocation_free`] uses dme's kernel at every size, so a warm call allocates
/// nothing at all (case (a) of the benches: 1.74 instead of 1.45 ms for the forward pass).
#[derive(Clone, Debug)]
pub struct Workspace<F> {
    pub(super) tapes: Vec<TileTape<F>>,
    pub(super) out: Vec<F>,
    /// The parameters with every weight transposed, for the allocation-free kernel.
    pub(super) wt: Vec<F>,
    /// Which parameters `wt` was made from.
    pub(super) wt_stamp: u64,
    /// Products with more rows go to `gemm`.
    pub(super) max_kernel_rows: usize,
}

impl<F> Workspace<F> {
    /// An empty workspace: dme's kernel up to 256 rows per product, `gemm` above.
    pub fn new() -> Self {
        Workspace {
            tapes: Vec::new(),
            out: Vec::new(),
            wt: Vec::new(),
            wt_stamp: 0,
            max_kernel_rows: crate::kernel::ROWS_KERNEL_MAX_ROWS,
        }
    }
    /// An empty workspace that never calls `gemm`, so warm calls allocate nothing at any batch
    /// size.
    pub fn allocation_free() -> Self {
        Workspace { max_kernel_rows: usize::MAX, ..Self::new() }
    }
}

impl<F> Default for Workspace<F> {
    fn default() -> Self {
        Self::new()
    }
}
