//! The batch passes: [`SetNetwork::forward`], [`SetNetwork::forward_with`],
//! [`SetNetwork::forward_tape`], [`SetNetwork::vjp`] and [`SetNetwork::jvp`] split a batch into
//! tiles, run the tile passes in fixed groups (in parallel when the work pays for it) and sum
//! each group's parameter gradient in group order, so results never depend on the thread count.

use super::input::{Gradients, InputArrays, NetworkInput};
use super::tape::{Scratch, Tape, TileTape, Workspace};
use super::SetNetwork;
use crate::error::{check_finite, Error, Result};
use crate::layer::{DenseSlot, FastWeights};
use crate::scalar::Scalar;
use ndarray::{Array2, ArrayView2};
use rayon::prelude::*;

/// At most this many groups of tiles accumulate parameter gradients side by side.
const MAX_GROUPS: usize = 16;

impl<F: Scalar> SetNetwork<F> {
    /// The output for every sample, `[batch, output_dim]` (parallel over tiles, no tape).
    pub fn forward(&self, input: &NetworkInput<F>) -> Result<Array2<F>> {
        let mut ws = Workspace::new();
        Ok(self.forward_with(input, &mut ws)?.to_owned())
    }

    /// [`SetNetwork::forward`] into a reusable workspace: no allocation once the workspace has
    /// seen a batch of this shape. Matches the tape path to rounding (the same kernels).
    pub fn forward_with<'w>(
        &self,
        input: &NetworkInput<F>,
        ws: &'w mut Workspace<F>,
    ) -> Result<ArrayView2<'w, F>> {
        self.check_input(input)?;
        let batch = input.batch;
        let out_dim = self.plan.out;
        let ts = Self::tile_sets(input);
        let n_tiles = batch.div_ceil(ts);
        let (groups, per) = group_plan(n_tiles);
        ws.out.resize(batch * out_dim, F::zero());
        if ws.wt_stamp != self.stamp || ws.wt.len() != self.params.len() {
            ws.wt.clear();
            ws.wt.extend_from_slice(&self.params);
            let plan = &self.plan;
            let slots = plan
                .branches
                .iter()
                .flat_map(|b| &b.layers)
                .chain(plan.flat.iter().flat_map(|f| &f.layers))
                .chain(&plan.head);
            for slot in slots {
                slot.write_transposed(&self.params, &mut ws.wt);
            }
            ws.wt_stamp = self.stamp;
        }
        let ws_wt = std::mem::take(&mut ws.wt);
        let max_rows = ws.max_kernel_rows;
        if ws.tapes.len() < groups {
            ws.tapes.resize_with(groups, TileTape::default);
        }
        let run_group = |g: usize, tt: &mut TileTape<F>, out: &mut [F]| {
            let (t0, t1) = (g * per, ((g + 1) * per).min(n_tiles));
            let base = t0 * ts;
            for tile in t0..t1 {
                let (s0, s1) = (tile * ts, ((tile + 1) * ts).min(batch));
                self.forward_tile(input, s0, s1, tt, Some(FastWeights { wt: &ws_wt, max_rows }));
                out[(s0 - base) * out_dim..(s1 - base) * out_dim]
                    .copy_from_slice(self.tile_output(tt));
            }
        };
        let chunk = per * ts * out_dim;
        if self.parallel(groups, input) {
            ws.tapes[..groups]
                .par_iter_mut()
                .zip(ws.out.par_chunks_mut(chunk))
                .enumerate()
                .for_each(|(g, (tt, out))| run_group(g, tt, out));
        } else {
            // the same groups in order: the result does not depend on this choice
            ws.tapes[..groups]
                .iter_mut()
                .zip(ws.out.chunks_mut(chunk))
                .enumerate()
                .for_each(|(g, (tt, out))| run_group(g, tt, out));
        }
        ws.wt = ws_wt;
        if ws.out[..batch * out_dim].iter().any(|v| !v.is_finite()) {
            return Err(self.diagnose_overflow(input));
        }
        Ok(ArrayView2::from_shape((batch, out_dim), &ws.out[..]).expect("shape"))
    }

    /// The forward pass, recording what [`SetNetwork::vjp`] and [`SetNetwork::jvp`] need.
    pub fn forward_tape<'a>(&self, input: &'a NetworkInput<F>) -> Result<Tape<'a, F>> {
        self.check_input(input)?;
        let batch = input.batch;
        let ts = Self::tile_sets(input);
        let n_tiles = batch.div_ceil(ts);
        let mut tiles: Vec<TileTape<F>> = {
            let mut pool = self.recycle.0.lock().unwrap_or_else(|e| e.into_inner());
            let keep = pool.len().saturating_sub(n_tiles);
            let mut t = pool.split_off(keep);
            t.resize_with(n_tiles, TileTape::default);
            t
        };
        let work = |(i, tt): (usize, &mut TileTape<F>)| {
            self.forward_tile(input, i * ts, ((i + 1) * ts).min(batch), tt, None)
        };
        if self.parallel(n_tiles, input) {
            tiles.par_iter_mut().enumerate().for_each(work);
        } else {
            tiles.iter_mut().enumerate().for_each(work);
        }
        let out_dim = self.plan.out;
        let mut output = Array2::zeros((batch, out_dim));
        {
            let o = output.as_slice_mut().expect("standard");
            for tt in &tiles {
                o[tt.s0 * out_dim..tt.s1 * out_dim].copy_from_slice(self.tile_output(tt));
            }
        }
        if output.iter().any(|v| !v.is_finite()) {
            return Err(self.diagnose_overflow(input));
        }
        Ok(Tape { stamp: self.stamp, recycle: self.recycle.clone(), input, tiles, output })
    }

    /// Why a forward pass over finite inputs and parameters gave non-finite values (the slow
    /// path of an error): the first pooled value that is not finite names its set, pooling and
    /// feature; otherwise a layer of the flat branch or the head overflowed.
    fn diagnose_overflow(&self, input: &NetworkInput<F>) -> crate::error::Error {
        let mut tt = TileTape::default();
        let ts = Self::tile_sets(input);
        for tile in 0..input.batch.div_ceil(ts) {
            let (s0, s1) = (tile * ts, ((tile + 1) * ts).min(input.batch));
            self.forward_tile(input, s0, s1, &mut tt, None);
            let c = self.plan.concat;
            for (b, spec) in self.plan.branches.iter().zip(&self.spec.sets) {
                for (k, pooling) in b.poolings.iter().enumerate() {
                    for j in 0..b.d_phi {
                        let col = b.col + k * b.d_phi + j;
                        if let Some(s) = (0..s1 - s0).find(|&s| !tt.concat[s * c + col].is_finite())
                        {
                            return crate::error::Error::Overflow(format!(
                                "{pooling:?} pooling of set {:?}, feature {j}, sample {}: {}",
                                spec.name,
                                s0 + s,
                                crate::pool::overflow_reason::<F>(*pooling, "phi")
                            ));
                        }
                    }
                }
            }
        }
        crate::error::Error::Overflow(
            "a layer of the flat branch or the head overflows (the \
            weights are too large for this float type)"
                .into(),
        )
    }

    /// Whether a pass over `input` in `units` parallel pieces (groups or tiles) should use other
    /// threads: more than one piece, and enough work to pay for waking them (rayon's hand-off
    /// costs tens of microseconds, a small network's whole minibatch less). Only the schedule
    /// changes: groups and their summation order are the same either way.
    pub(super) fn parallel(&self, units: usize, input: &NetworkInput<F>) -> bool {
        const MIN_PARALLEL_MACS: usize = 1 << 20;
        if units <= 1 {
            return false;
        }
        let layer_params =
            |slots: &[DenseSlot]| slots.iter().map(|l| l.din * l.dout).sum::<usize>();
        let rows: usize = self
            .plan
            .branches
            .iter()
            .zip(&input.sets)
            .map(|(b, s)| s.n_rows() * layer_params(&b.layers))
            .sum();
        let per_sample = self.plan.flat.iter().map(|f| layer_params(&f.layers)).sum::<usize>()
            + layer_params(&self.plan.head);
        rows + input.batch * per_sample >= MIN_PARALLEL_MACS
    }

    pub(super) fn check_tape(&self, tape: &Tape<F>) -> Result<()> {
        if tape.stamp != self.stamp {
            return Err(Error::StaleTape("by another network or before the parameters changed"));
        }
        Ok(())
    }

    /// Reverse mode: gradients with respect to the parameters (and, with `input_grads`, the
    /// inputs) of `<cotangent, output>`. `cotangent` is `[batch, output_dim]`.
    pub fn vjp(
        &self,
        tape: &Tape<F>,
        cotangent: ArrayView2<F>,
        input_grads: bool,
    ) -> Result<Gradients<F>> {
        let mut params = vec![F::zero(); self.num_params()];
        let inputs = self.vjp_accumulate(tape, cotangent, &mut params, input_grads)?;
        Ok(Gradients { params, inputs })
    }

    /// Like [`SetNetwork::vjp`] but adds the parameter gradient into `grad` (reusing its
    /// allocation in training loops).
    pub fn vjp_accumulate(
        &self,
        tape: &Tape<F>,
        cotangent: ArrayView2<F>,
        grad: &mut [F],
        input_grads: bool,
    ) -> Result<Option<InputArrays<F>>> {
        self.check_tape(tape)?;
        self.layout.check_len(grad.len())?;
        let want = [tape.input.batch, self.plan.out];
        if cotangent.shape() != want {
            return Err(Error::Shape {
                what: "output cotangent".into(),
                expected: want.to_vec(),
                found: cotangent.shape().to_vec(),
            });
        }
        let cot = cotangent.as_standard_layout();
        let cot = cot.as_slice().expect("standard");
        check_finite("output cotangent", cot)?;
        let out_dim = self.plan.out;
        let tiles_dx = self.backward_groups(tape, grad, input_grads, |tt, _| {
            Ok(cot[tt.s0 * out_dim..tt.s1 * out_dim].to_vec())
        })?;
        Ok(input_grads.then(|| self.assemble_inputs(tape.input, tiles_dx)))
    }

    /// The tangent pass and then the backward pass, tile by tile, while each tile's
    /// activations are still in cache: for every tile, the output tangent `jv` of `tangent`
    /// ([`SetNetwork::jvp`] without an input tangent) goes through `cotangent(first_sample, jv,
    /// cot)`, which writes the tile's output cotangent into `cot` (both `[tile samples,
    /// output_dim]`, row-major), and the parameter gradient of that cotangent is added into
    /// `grad`. The result is bit for bit that of [`SetNetwork::jvp`] followed by
    /// [`SetNetwork::vjp_accumulate`] on the cotangents `cotangent` gives, with one pass over the
    /// tape instead of two: a Gauss-Newton or Fisher-vector product `Jᵀ M J v`, where `cotangent`
    /// applies `M` to each sample's `J v`.
    ///
    /// ```
    /// # use dme::{EmbeddingSpec, HeadSpec, NetworkInput, Pooling};
    /// # use dme::{SetBatch, SetNetwork, SetNetworkSpec};
    /// # use rand::SeedableRng;
    /// let spec = SetNetworkSpec {
    ///     sets: vec![EmbeddingSpec::new("x", 2, vec![8], vec![Pooling::Softmax])],
    ///     flat: None,
    ///     head: Some(HeadSpec::new(vec![8], 2)),
    /// };
    /// let net = SetNetwork::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
    /// let x = SetBatch::new(ndarray::array![[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]], vec![0, 2, 3])?;
    /// let input = NetworkInput::new(vec![("x", x)], None)?;
    /// let tape = net.forward_tape(&input)?;
    /// let v = vec![0.1; net.num_params()];
    /// // J^T J v in one pass, and in two
    /// let mut fused = vec![0.0; net.num_params()];
    /// net.jvp_vjp_accumulate(&tape, &v, |_, jv, cot| cot.copy_from_slice(jv), &mut fused)?;
    /// let jv = net.jvp(&tape, &v, None)?;
    /// assert_eq!(fused, net.vjp(&tape, jv.view(), false)?.params);
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn jvp_vjp_accumulate(
        &self,
        tape: &Tape<F>,
        tangent: &[F],
        cotangent: impl Fn(usize, &[F], &mut [F]) + Sync,
        grad: &mut [F],
    ) -> Result<()> {
        self.check_tape(tape)?;
        self.layout.check_len(tangent.len())?;
        self.layout.check_len(grad.len())?;
        check_finite("parameter tangent", tangent)?;
        let input = tape.input;
        self.backward_groups(tape, grad, false, |tt, s| {
            let jv = self.jvp_tile(input, tt, tangent, None, s);
            if jv.iter().any(|v| !v.is_finite()) {
                return Err(Error::Overflow(format!(
                    "the output tangent of samples {}..{} leaves the range of {} (the tangent or \
                        the parameters are too large for this float type)",
                    tt.s0,
                    tt.s1,
                    F::NAME
                )));
            }
            let mut cot = vec![F::zero(); jv.len()];
            cotangent(tt.s0, &jv, &mut cot);
            check_finite("output cotangent", &cot)?;
            Ok(cot)
        })?;
        Ok(())
    }

    /// The backward pass over every tile of `tape`, in its fixed group, the tile's output
    /// cotangent given by `cot_of` (which may use the scratch); adds the parameter gradient into
    /// `grad` and returns the tiles' input gradients (with `input_grads`). Each tile's gradient
    /// starts from zero and is added into its group's f64 sum; the groups' sums are added in
    /// group order and rounded once: a fixed order, and no running sum in F over the tiles of a
    /// large batch (crate::sum). A group of one tile keeps its tile's gradient as it is. On an
    /// error `grad` is unchanged.
    fn backward_groups(
        &self,
        tape: &Tape<F>,
        grad: &mut [F],
        input_grads: bool,
        cot_of: impl Fn(&TileTape<F>, &mut Scratch<F>) -> Result<Vec<F>> + Sync,
    ) -> Result<Vec<InputArrays<F>>> {
        let n_tiles = tape.tiles.len();
        let (groups, per) = group_plan(n_tiles);
        let input = tape.input;
        let np = self.num_params();
        let run = |g: usize| -> GroupResult<F> {
            let (t0, t1) = (g * per, ((g + 1) * per).min(n_tiles));
            let mut s = self.recycle.scratch();
            let mut tile_grad = std::mem::take(&mut s.grad);
            let several = t1 - t0 > 1;
            s.sum.clear();
            if several {
                s.sum.resize(np, 0.0);
            }
            let mut dxs = Vec::new();
            for (k, tt) in tape.tiles[t0..t1].iter().enumerate() {
                let cot = match cot_of(tt, &mut s) {
                    Ok(c) => c,
                    Err(e) => {
                        s.grad = tile_grad;
                        return (s, Err(e));
                    }
                };
                if k == 0 {
                    tile_grad.clear();
                    tile_grad.resize(np, F::zero());
                } else {
                    tile_grad.fill(F::zero());
                }
                let mut dx = input_grads.then(|| InputArrays { sets: Vec::new(), flat: None });
                self.backward_tile(input, tt, &cot, &mut tile_grad, &mut s, dx.as_mut());
                if several {
                    crate::sum::add_row(&mut s.sum, &tile_grad);
                }
                dxs.extend(dx);
            }
            s.grad = tile_grad;
            (s, Ok(dxs))
        };
        let results: Vec<GroupResult<F>> = if self.parallel(groups, input) {
            (0..groups).into_par_iter().map(run).collect()
        } else {
            (0..groups).map(run).collect()
        };
        let mut tiles_dx = Vec::new();
        let mut done = Vec::with_capacity(results.len());
        let mut failed = None;
        for (s, dxs) in results {
            done.push(s);
            match dxs {
                Ok(d) => tiles_dx.extend(d),
                Err(e) => failed = failed.or(Some(e)),
            }
        }
        if failed.is_none() {
            // finite inputs can still give gradients beyond F's range (a cotangent of 3e38):
            // refused as the forward pass refuses its overflow, before `grad` is touched
            let overflow = |i: usize| {
                Error::Overflow(format!(
                    "the gradient of {} leaves the range of {} (the cotangent or the parameters \
                        are too large for this float type)",
                    self.param_name(i),
                    F::NAME
                ))
            };
            match done.as_slice() {
                // one addition, rounded once, as the f64 path would give
                [s] if s.sum.is_empty() => {
                    match grad.iter().zip(&s.grad).position(|(&g, &v)| !(g + v).is_finite()) {
                        Some(i) => failed = Some(overflow(i)),
                        None => grad.iter_mut().zip(&s.grad).for_each(|(g, &v)| *g += v),
                    }
                }
                _ => {
                    let mut total = vec![0.0f64; grad.len()];
                    for s in &done {
                        if s.sum.is_empty() {
                            crate::sum::add_row(&mut total, &s.grad);
                        } else {
                            total.iter_mut().zip(&s.sum).for_each(|(t, &v)| *t += v);
                        }
                    }
                    match grad
                        .iter()
                        .zip(&total)
                        .position(|(&g, &t)| !F::cast_from(g.as_f64() + t).is_finite())
                    {
                        Some(i) => failed = Some(overflow(i)),
                        None => crate::sum::add_rounded(grad, &total),
                    }
                }
            }
        }
        if failed.is_none() {
            failed = check_input_grads(&tiles_dx).err();
        }
        self.recycle.give_back(done);
        failed.map_or(Ok(tiles_dx), Err)
    }

    pub(super) fn assemble_inputs(
        &self,
        input: &NetworkInput<F>,
        tiles: Vec<InputArrays<F>>,
    ) -> InputArrays<F> {
        let sets = self
            .plan
            .branches
            .iter()
            .enumerate()
            .map(|(bi, b)| {
                let mut data = Vec::with_capacity(input.sets[bi].n_rows() * b.din);
                for t in &tiles {
                    data.extend(t.sets[bi].iter().copied());
                }
                Array2::from_shape_vec((input.sets[bi].n_rows(), b.din), data).expect("shape")
            })
            .collect();
        let flat = self.plan.flat.as_ref().map(|f| {
            let mut data = Vec::with_capacity(input.batch * f.din);
            for t in &tiles {
                data.extend(t.flat.as_ref().expect("flat grads").iter().copied());
            }
            Array2::from_shape_vec((input.batch, f.din), data).expect("shape")
        });
        InputArrays { sets, flat }
    }

    /// Forward mode: the output tangent `[batch, output_dim]` for the parameter tangent `tangent`
    /// (the layout's order) and an optional input tangent.
    pub fn jvp(
        &self,
        tape: &Tape<F>,
        tangent: &[F],
        input_tangent: Option<&InputArrays<F>>,
    ) -> Result<Array2<F>> {
        self.check_tape(tape)?;
        self.layout.check_len(tangent.len())?;
        check_finite("parameter tangent", tangent)?;
        let input = tape.input;
        if let Some(d) = input_tangent {
            self.check_input_arrays(input, d)?;
        }
        let out_dim = self.plan.out;
        let n_tiles = tape.tiles.len();
        let (groups, per) = group_plan(n_tiles);
        let run = |g: usize| -> (Vec<F>, Scratch<F>) {
            let (t0, t1) = (g * per, ((g + 1) * per).min(n_tiles));
            let mut s = self.recycle.scratch();
            let mut out = Vec::new();
            for tt in &tape.tiles[t0..t1] {
                out.extend(self.jvp_tile(input, tt, tangent, input_tangent, &mut s));
            }
            (out, s)
        };
        let parts: Vec<(Vec<F>, Scratch<F>)> = if self.parallel(groups, input) {
            (0..groups).into_par_iter().map(run).collect()
        } else {
            (0..groups).map(run).collect()
        };
        let mut data = Vec::with_capacity(input.batch * out_dim);
        let mut done = Vec::with_capacity(parts.len());
        for (out, s) in parts {
            data.extend_from_slice(&out);
            done.push(s);
        }
        self.recycle.give_back(done);
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::Overflow(format!(
                "the output tangent of sample {}, output {} leaves the range of {} (the tangent or \
                    the parameters are too large for this float type)",
                i / out_dim.max(1),
                i % out_dim.max(1),
                F::NAME
            )));
        }
        Ok(Array2::from_shape_vec((input.batch, out_dim), data).expect("shape"))
    }

    pub(super) fn check_input_arrays(
        &self,
        input: &NetworkInput<F>,
        d: &InputArrays<F>,
    ) -> Result<()> {
        if d.sets.len() != input.sets.len() {
            return Err(Error::Input(format!(
                "the input tangent has {} set arrays, the input {}",
                d.sets.len(),
                input.sets.len()
            )));
        }
        for (i, (a, s)) in d.sets.iter().zip(&input.sets).enumerate() {
            if a.dim() != (s.n_rows(), s.dim()) {
                return Err(Error::Shape {
                    what: format!("input tangent of set {i}"),
                    expected: vec![s.n_rows(), s.dim()],
                    found: a.shape().to_vec(),
                });
            }
            check_finite("input tangent", a.as_standard_layout().as_slice().expect("standard"))?;
        }
        match (&d.flat, &input.flat) {
            (Some(a), Some(f)) if a.dim() != f.dim() => Err(Error::Shape {
                what: "flat input tangent".into(),
                expected: f.shape().to_vec(),
                found: a.shape().to_vec(),
            }),
            (None, Some(_)) => Err(Error::Input("the input tangent needs a flat part".into())),
            (Some(_), None) => Err(Error::Input(
                "the input tangent has a flat part but the network has no flat input".into(),
            )),
            (Some(a), _) => check_finite(
                "flat input tangent",
                a.as_standard_layout().as_slice().expect("standard"),
            ),
            _ => Ok(()),
        }
    }
}

/// The input gradients of a backward pass, refused when one is not finite.
fn check_input_grads<F: Scalar>(tiles: &[InputArrays<F>]) -> Result<()> {
    for t in tiles {
        let sets = t.sets.iter().enumerate().map(|(i, a)| (format!("set input {i}"), a));
        for (what, a) in sets.chain(t.flat.iter().map(|a| ("the flat input".to_string(), a))) {
            if a.iter().any(|v| !v.is_finite()) {
                return Err(Error::Overflow(format!(
                    "the gradient of {what} leaves the range of {} (the cotangent or the \
                        parameters are too large for this float type)",
                    F::NAME
                )));
            }
        }
    }
    Ok(())
}

/// One group's backward pass: its scratch (holding its gradient) and its tiles' input gradients.
type GroupResult<F> = (Scratch<F>, Result<Vec<InputArrays<F>>>);

/// How tiles are grouped for parallel work: `(groups, tiles per group)`; group `g` holds tiles
/// `g * per .. min((g + 1) * per, n_tiles)`. It depends only on the number of tiles, never on the
/// number of threads, so the order of every gradient sum is fixed.
fn group_plan(n_tiles: usize) -> (usize, usize) {
    if n_tiles == 0 {
        return (0, 1);
    }
    let per = n_tiles.div_ceil(MAX_GROUPS);
    (n_tiles.div_ceil(per), per)
}
