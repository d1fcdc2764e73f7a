//! The three passes over one tile, side by side so that they stay in step: the forward pass
//! (recording a [`TileTape`]), the backward pass (VJP) and the tangent pass (JVP). Each runs
//! the set branches (phi, then the pooling(s) into the concatenation), the flat branch and the
//! head in the same order.

use super::chain::{chain_backward, chain_forward, chain_jvp, copy_block};
use super::input::{InputArrays, NetworkInput};
use super::tape::{Scratch, TileTape};
use super::SetNetwork;
use crate::layer::FastWeights;
use crate::pool::PoolIo;
use crate::scalar::Scalar;
use ndarray::Array2;

/// Defines `fn $name(&self, args) -> ret` that runs `$imp` (an `#[inline(always)]` method)
/// compiled for the CPU's best instruction set, see [`crate::kernel::isa`]. Release builds
/// target the x86-64 baseline (SSE2); this vectorises dme's own loops with AVX2 or AVX-512
/// without a `target-cpu` flag. Every level computes the same operations in the same order.
macro_rules! isa_dispatch {
    ($name:ident, $imp:ident, ($($arg:ident : $ty:ty),*) $(-> $ret:ty)?) => {
        pub(super) fn $name(&self, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable =
                    "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
                unsafe fn v4<F: Scalar>(me: &SetNetwork<F>, $($arg: $ty),*) $(-> $ret)? {
                    me.$imp($($arg),*)
                }
                #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
                unsafe fn v3<F: Scalar>(me: &SetNetwork<F>, $($arg: $ty),*) $(-> $ret)? {
                    me.$imp($($arg),*)
                }
                match crate::kernel::isa() {
                    // SAFETY: the CPU has the features these copies are compiled for.
                    crate::kernel::Isa::V4 => return unsafe { v4(self, $($arg),*) },
                    crate::kernel::Isa::V3 => return unsafe { v3(self, $($arg),*) },
                    crate::kernel::Isa::Base => {}
                }
            }
            self.$imp($($arg),*)
        }
    };
}

impl<F: Scalar> SetNetwork<F> {
    /// Where pooling `k` of set input `bi` reads and writes in a tile (forward, VJP and JVP alike).
    #[inline(always)]
    fn pool_io<'a>(
        &self,
        bi: usize,
        k: usize,
        h: &'a [F],
        offsets: &'a [usize],
        beta: &'a [F],
    ) -> PoolIo<'a, F> {
        let (b, plan) = (&self.plan.branches[bi], &self.plan);
        PoolIo {
            h,
            d: b.d_phi,
            offsets,
            beta,
            stride: plan.concat,
            col: b.col + k * b.d_phi,
            mean_scale: self.mean_scales[bi],
        }
    }

    // The forward pass of one tile (samples `s0..s1`) into `tt`.
    isa_dispatch!(forward_tile, forward_tile_impl, (input: &NetworkInput<F>, s0: usize, s1: usize,
        tt: &mut TileTape<F>, fast: Option<FastWeights<'_, F>>));

    #[inline(always)]
    pub(super) fn forward_tile_impl(
        &self,
        input: &NetworkInput<F>,
        s0: usize,
        s1: usize,
        tt: &mut TileTape<F>,
        fast: Option<FastWeights<'_, F>>,
    ) {
        let p = &self.params;
        let plan = &self.plan;
        let t = s1 - s0;
        tt.s0 = s0;
        tt.s1 = s1;
        tt.concat.resize(t * plan.concat, F::zero());
        tt.branch.resize_with(plan.branches.len(), Vec::new);
        tt.weights.resize_with(plan.branches.len(), Vec::new);
        for (bi, (b, x)) in plan.branches.iter().zip(&input.sets).enumerate() {
            let offs = &x.offsets()[s0..=s1];
            let (r0, r1) = (offs[0], offs[t]);
            let xs = &x.as_slice()[r0 * b.din..r1 * b.din];
            chain_forward(&b.layers, p, fast, xs, r1 - r0, &mut tt.branch[bi]);
            let h: &[F] = tt.branch[bi].last().map_or(xs, |v| v.as_slice());
            let w = &mut tt.weights[bi];
            if b.beta.is_some() {
                w.resize(h.len(), F::zero());
            }
            tt.scratch.resize(2 * b.d_phi, 0.0);
            let beta = b.beta.map_or(&[][..], |o| &p[o..o + b.d_phi]);
            for (k, pool) in b.poolings.iter().enumerate() {
                let io = self.pool_io(bi, k, h, offs, beta);
                pool.forward_tile(&io, &mut tt.concat, w, &mut tt.scratch, fast.is_none());
            }
        }
        if let Some(f) = &plan.flat {
            let xs = &input.flat_slice()[s0 * f.din..s1 * f.din];
            chain_forward(&f.layers, p, fast, xs, t, &mut tt.flat);
            let out: &[F] = tt.flat.last().map_or(xs, |v| v.as_slice());
            copy_block(out, f.dout, 0, &mut tt.concat, plan.concat, f.col, f.dout, t);
        }
        chain_forward(&plan.head, p, fast, &tt.concat, t, &mut tt.head);
    }

    pub(super) fn tile_output<'t>(&self, tt: &'t TileTape<F>) -> &'t [F] {
        tt.head.last().map_or(&tt.concat, |v| v.as_slice())
    }

    // Backward through one tile; `dout` is the tile's output cotangent. Accumulates parameter
    // gradients into `grad`; with `dx`, writes the tile's input gradients there.
    isa_dispatch!(backward_tile, backward_tile_impl, (input: &NetworkInput<F>, tt: &TileTape<F>,
        dout: &[F], grad: &mut [F], s: &mut Scratch<F>, dx: Option<&mut InputArrays<F>>));

    #[inline(always)]
    pub(super) fn backward_tile_impl(
        &self,
        input: &NetworkInput<F>,
        tt: &TileTape<F>,
        dout: &[F],
        grad: &mut [F],
        s: &mut Scratch<F>,
        dx: Option<&mut InputArrays<F>>,
    ) {
        let p = &self.params;
        let plan = &self.plan;
        let (s0, s1) = (tt.s0, tt.s1);
        let t = s1 - s0;
        s.a.clear();
        s.a.extend_from_slice(dout);
        chain_backward(
            &plan.head, p, &tt.concat, &tt.head, t, grad, &mut s.a, &mut s.b, true, &mut s.acc,
        );
        std::mem::swap(&mut s.a, &mut s.dcat); // dcat = dL/dconcat
        let mut dx = dx;
        s.sets.resize_with(plan.branches.len(), Default::default);
        if let Some(f) = &plan.flat {
            s.a.resize(t * f.dout, F::zero());
            copy_block(&s.dcat, plan.concat, f.col, &mut s.a, f.dout, 0, f.dout, t);
            let xs = &input.flat_slice()[s0 * f.din..s1 * f.din];
            let want = dx.is_some();
            chain_backward(
                &f.layers, p, xs, &tt.flat, t, grad, &mut s.a, &mut s.b, want, &mut s.acc,
            );
            if let Some(d) = dx.as_deref_mut() {
                d.flat = Some(Array2::from_shape_vec((t, f.din), s.a.clone()).expect("shape"));
            }
        }
        for (bi, (b, x)) in plan.branches.iter().zip(&input.sets).enumerate() {
            let offs = &x.offsets()[s0..=s1];
            let (r0, r1) = (offs[0], offs[t]);
            let n = r1 - r0;
            let xs = &x.as_slice()[r0 * b.din..r1 * b.din];
            let h: &[F] = tt.branch[bi].last().map_or(xs, |v| v.as_slice());
            // each set input has its own pair of buffers, whose sizes stay the same from tile to
            // tile: shared ones were shrunk by the head and zeroed again as they grew (a tile's
            // rows x phi, every tile). Every row belongs to a set with at least one element, so
            // the first pooling writes all of `da`, whatever it held.
            let (da, db) = &mut s.sets[bi];
            da.resize(n * b.d_phi, F::zero());
            let beta = b.beta.map_or(&[][..], |o| &p[o..o + b.d_phi]);
            let dbeta = crate::sum::zeros(&mut s.dbeta, if b.beta.is_some() { b.d_phi } else { 0 });
            for (k, pool) in b.poolings.iter().enumerate() {
                let io = self.pool_io(bi, k, h, offs, beta);
                pool.backward_tile(
                    &io,
                    &tt.concat,
                    &tt.weights[bi],
                    &s.dcat,
                    da,
                    dbeta,
                    &mut s.small,
                    k == 0,
                );
            }
            if let Some(o) = b.beta {
                crate::sum::add_rounded(&mut grad[o..o + b.d_phi], dbeta);
            }
            let want = dx.is_some();
            chain_backward(&b.layers, p, xs, &tt.branch[bi], n, grad, da, db, want, &mut s.acc);
            if let Some(d) = dx.as_deref_mut() {
                d.sets.push(Array2::from_shape_vec((n, b.din), da.clone()).expect("shape"));
            }
        }
    }

    isa_dispatch!(jvp_tile, jvp_tile_impl, (input: &NetworkInput<F>, tt: &TileTape<F>, tp: &[F], dx:
        Option<&InputArrays<F>>, s: &mut Scratch<F>) -> Vec<F>);

    #[inline(always)]
    pub(super) fn jvp_tile_impl(
        &self,
        input: &NetworkInput<F>,
        tt: &TileTape<F>,
        tp: &[F],
        dx: Option<&InputArrays<F>>,
        s: &mut Scratch<F>,
    ) -> Vec<F> {
        let p = &self.params;
        let plan = &self.plan;
        let (s0, s1) = (tt.s0, tt.s1);
        let t = s1 - s0;
        s.dcat.clear();
        s.dcat.resize(t * plan.concat, F::zero());
        for (bi, (b, x)) in plan.branches.iter().zip(&input.sets).enumerate() {
            let offs = &x.offsets()[s0..=s1];
            let (r0, r1) = (offs[0], offs[t]);
            let n = r1 - r0;
            let xs = &x.as_slice()[r0 * b.din..r1 * b.din];
            let has_dx = dx.is_some();
            s.a.clear();
            match dx {
                Some(d) => s.a.extend_from_slice(
                    &d.sets[bi].as_slice().expect("standard")[r0 * b.din..r1 * b.din],
                ),
                None => s.a.resize(n * b.din, F::zero()),
            }
            chain_jvp(&b.layers, p, tp, xs, &tt.branch[bi], n, &mut s.a, &mut s.b, has_dx);
            let h: &[F] = tt.branch[bi].last().map_or(xs, |v| v.as_slice());
            let beta = b.beta.map_or(&[][..], |o| &p[o..o + b.d_phi]);
            let dbeta = b.beta.map_or(&[][..], |o| &tp[o..o + b.d_phi]);
            for (k, pool) in b.poolings.iter().enumerate() {
                let io = self.pool_io(bi, k, h, offs, beta);
                pool.jvp_tile(
                    &io,
                    &tt.concat,
                    &tt.weights[bi],
                    &s.a,
                    dbeta,
                    &mut s.dcat,
                    &mut s.small,
                    &mut s.acc,
                );
            }
        }
        if let Some(f) = &plan.flat {
            let xs = &input.flat_slice()[s0 * f.din..s1 * f.din];
            let has_dx = dx.is_some();
            s.a.clear();
            match dx {
                Some(d) => s.a.extend_from_slice(
                    &d.flat.as_ref().expect("checked").as_slice().expect("standard")
                        [s0 * f.din..s1 * f.din],
                ),
                None => s.a.resize(t * f.din, F::zero()),
            }
            chain_jvp(&f.layers, p, tp, xs, &tt.flat, t, &mut s.a, &mut s.b, has_dx);
            copy_block(&s.a, f.dout, 0, &mut s.dcat, plan.concat, f.col, f.dout, t);
        }
        let mut a = std::mem::take(&mut s.dcat);
        chain_jvp(&plan.head, p, tp, &tt.concat, &tt.head, t, &mut a, &mut s.b, true);
        a
    }
}
