//! An MLP chain (the layers of phi, of the flat branch or of the head) forward, backward and
//! in tangent mode, over the rows of one tile.

use crate::layer::{DenseSlot, FastWeights};
use crate::scalar::Scalar;

/// Runs an MLP chain forward over `n` rows; `acts[l]` receives layer `l`'s output.
#[inline(always)]
pub(super) fn chain_forward<F: Scalar>(
    layers: &[DenseSlot],
    p: &[F],
    fast: Option<FastWeights<'_, F>>,
    x: &[F],
    n: usize,
    acts: &mut Vec<Vec<F>>,
) {
    acts.resize_with(layers.len(), Vec::new);
    for (l, layer) in layers.iter().enumerate() {
        let (done, rest) = acts.split_at_mut(l);
        let input = if l == 0 { x } else { &done[l - 1] };
        layer.forward(p, fast, input, n, &mut rest[0]);
    }
}

/// Backward through an MLP chain. On entry `s.a` holds dL/d(chain output); on exit, when
/// `want_dx`, `s.a` holds dL/dx. `acc` is scratch for the bias sums.
#[allow(
    clippy::too_many_arguments,
    reason = "one chain's parameters, inputs, activations and its two ping-pong buffers, separate \
        borrows"
)]
#[inline(always)]
pub(super) fn chain_backward<F: Scalar>(
    layers: &[DenseSlot],
    p: &[F],
    x: &[F],
    acts: &[Vec<F>],
    n: usize,
    grad: &mut [F],
    a: &mut Vec<F>,
    b: &mut Vec<F>,
    want_dx: bool,
    acc: &mut Vec<f64>,
) {
    for l in (0..layers.len()).rev() {
        let input = if l == 0 { x } else { &acts[l - 1] };
        let need = l > 0 || want_dx;
        layers[l].backward(p, input, &acts[l], a, n, grad, if need { Some(b) } else { None }, acc);
        if need {
            std::mem::swap(a, b);
        }
    }
}

/// Tangent through an MLP chain: on entry `a` holds the input tangent (or is ignored when
/// `has_dx` is false); on exit `a` holds the output tangent.
#[allow(
    clippy::too_many_arguments,
    reason = "one chain's parameters, inputs, activations and its two ping-pong buffers, separate \
        borrows"
)]
#[inline(always)]
pub(super) fn chain_jvp<F: Scalar>(
    layers: &[DenseSlot],
    p: &[F],
    tp: &[F],
    x: &[F],
    acts: &[Vec<F>],
    n: usize,
    a: &mut Vec<F>,
    b: &mut Vec<F>,
    mut has_dx: bool,
) {
    for (l, layer) in layers.iter().enumerate() {
        let input = if l == 0 { x } else { &acts[l - 1] };
        layer.jvp(p, tp, input, &acts[l], if has_dx { Some(a.as_slice()) } else { None }, n, b);
        std::mem::swap(a, b);
        has_dx = true;
    }
    if !has_dx {
        // no layers and no input tangent: the output is the input (`n` rows of `x`), its
        // tangent zero
        a.clear();
        a.resize(x.len(), F::zero());
    }
}

#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "one chain's parameters, inputs, activations and its two ping-pong buffers, separate \
        borrows"
)]
pub(super) fn copy_block<F: Scalar>(
    src: &[F],
    src_stride: usize,
    src_col: usize,
    dst: &mut [F],
    dst_stride: usize,
    dst_col: usize,
    width: usize,
    rows: usize,
) {
    for r in 0..rows {
        dst[r * dst_stride + dst_col..r * dst_stride + dst_col + width]
            .copy_from_slice(&src[r * src_stride + src_col..r * src_stride + src_col + width]);
    }
}
