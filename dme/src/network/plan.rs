//! The plan of a network: where each layer's parameters sit in the flat buffer, where each
//! embedding's output sits in the concatenation, and the initial draws of the parameters.

use crate::layer::DenseSlot;
use crate::params::ParamLayout;
use crate::scalar::Scalar;
use crate::spec::SetNetworkSpec;
use crate::spec::{Activation, Init, Pooling};
use rand::Rng;

#[derive(Clone, Debug)]
pub(super) struct Branch {
    pub(super) layers: Vec<DenseSlot>,
    pub(super) poolings: Vec<Pooling>,
    pub(super) beta: Option<usize>,
    pub(super) din: usize,
    pub(super) d_phi: usize,
    pub(super) col: usize,
}

#[derive(Clone, Debug)]
pub(super) struct FlatBranch {
    pub(super) layers: Vec<DenseSlot>,
    pub(super) din: usize,
    pub(super) dout: usize,
    pub(super) col: usize,
}

#[derive(Clone, Debug)]
pub(super) struct Plan {
    pub(super) branches: Vec<Branch>,
    pub(super) flat: Option<FlatBranch>,
    pub(super) concat: usize,
    pub(super) head: Vec<DenseSlot>,
    pub(super) out: usize,
}

/// Lays out an MLP's layers; returns the slots and the output width.
pub(super) fn push_mlp(
    layout: &mut ParamLayout,
    prefix: &str,
    din: usize,
    widths: &[usize],
    acts: impl Fn(usize) -> Activation,
) -> (Vec<DenseSlot>, usize) {
    let mut slots = Vec::new();
    let mut d = din;
    for (i, &w) in widths.iter().enumerate() {
        let weight = layout.push(format!("{prefix}.{i}.weight"), vec![w, d]);
        let bias = layout.push(format!("{prefix}.{i}.bias"), vec![w]);
        slots.push(DenseSlot { weight, bias, din: d, dout: w, act: acts(i) });
        d = w;
    }
    (slots, d)
}

pub(super) fn build_plan(spec: &SetNetworkSpec) -> (Plan, ParamLayout) {
    let mut layout = ParamLayout::default();
    let mut col = 0;
    let mut branches = Vec::new();
    for s in &spec.sets {
        let (layers, d_phi) =
            push_mlp(&mut layout, &format!("{}.phi", s.name), s.input_dim, &s.phi, |_| {
                s.activation
            });
        let beta = s
            .pooling
            .contains(&Pooling::Softmax)
            .then(|| layout.push(format!("{}.beta", s.name), vec![d_phi]));
        branches.push(Branch {
            layers,
            poolings: s.pooling.to_vec(),
            beta,
            din: s.input_dim,
            d_phi,
            col,
        });
        col += s.pooling.len() * d_phi;
    }
    let flat = spec.flat.as_ref().map(|f| {
        let (layers, dout) =
            push_mlp(&mut layout, "flat", f.input_dim, &f.widths, |_| f.activation);
        let fb = FlatBranch { layers, din: f.input_dim, dout, col };
        col += dout;
        fb
    });
    let concat = col;
    let (head, out) = match &spec.head {
        Some(h) => {
            let mut widths = h.widths.clone();
            widths.push(h.output_dim);
            let n = widths.len();
            push_mlp(&mut layout, "head", concat, &widths, |i| {
                if i + 1 == n {
                    h.output_activation
                } else {
                    h.activation
                }
            })
        }
        None => (Vec::new(), concat),
    };
    (Plan { branches, flat, concat, head, out }, layout)
}

pub(super) fn init_params<F: Scalar, R: Rng + ?Sized>(
    spec: &SetNetworkSpec,
    plan: &Plan,
    layout: &ParamLayout,
    rng: &mut R,
) -> Vec<F> {
    let mut p = vec![F::zero(); layout.len()];
    let mut fill = |slot: &DenseSlot, init: Init, p: &mut Vec<F>| {
        let w = ndarray::ArrayViewMut2::from_shape(
            (slot.dout, slot.din),
            &mut p[slot.weight..slot.weight + slot.dout * slot.din],
        )
        .expect("layout");
        init.fill(w, rng);
    };
    for (s, b) in spec.sets.iter().zip(&plan.branches) {
        for l in &b.layers {
            fill(l, s.init, &mut p);
        }
    }
    if let (Some(f), Some(fb)) = (&spec.flat, &plan.flat) {
        for l in &fb.layers {
            fill(l, f.init, &mut p);
        }
    }
    if let Some(h) = &spec.head {
        let n = plan.head.len();
        for (i, l) in plan.head.iter().enumerate() {
            fill(l, if i + 1 == n { h.output_init } else { h.init }, &mut p);
        }
    }
    // betas last, so that adding softmax to a spec does not change the other weights' draws
    for (s, b) in spec.sets.iter().zip(&plan.branches) {
        if let Some(off) = b.beta {
            for (i, v) in s.beta_init.sample(b.d_phi, rng).into_iter().enumerate() {
                p[off + i] = F::cast_from(v);
            }
        }
    }
    p
}
