//! Poolings over sets: mean (eq. 7), max (eq. 8), softmax with a per-feature temperature
//! beta (eq. 9), sum and min; each with forward, VJP and JVP. A *multi-pooling* is a list of
//! poolings whose outputs are concatenated in list order, all computed from one feature pass.
//!
//! ```
//! use dme::{pool, Pooling, SetBatch};
//! use ndarray::array;
//! let x = SetBatch::new(array![[1.0, 4.0], [3.0, 2.0], [5.0, 5.0]], vec![0, 2, 3, 3])?;
//! let y = pool::forward(&[Pooling::Mean, Pooling::Max], &x, None)?;
//! assert_eq!(y, array![[2.0, 3.0, 3.0, 4.0], [5.0, 5.0, 5.0, 5.0], [0.0, 0.0, 0.0, 0.0]]);
//! # Ok::<(), dme::Error>(())
//! ```
//!
//! Conventions:
//! - An empty set pools to zeros, with zero gradients.
//! - Ties: where several elements share the maximum (minimum) of a feature, the cotangent of
//!   that feature is split evenly among them, and the JVP is the mean of their tangents, so
//!   VJP and JVP stay transposes of each other.
//! - Softmax subtracts, per set and feature, the maximum of `beta_j * phi_ij` before `exp`,
//!   so it stays finite for any finite beta whose products `beta_j * phi_ij` are finite, that
//!   is `|beta_j * phi_ij| <= F::MAX` (3.4e38 for f32; tested to |beta| = 1e4). Beyond that
//!   bound, and where a mean or sum overflows, the result is [`Error::Overflow`] naming the
//!   set and feature, never NaN. Negative beta weights the
//!   smallest values: beta → -∞ gives the min, beta → 0 the mean, beta → +∞ the max. For
//!   beta > 0: `max - m <= (N - 1) / (e * beta)`.

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use crate::spec::Pooling;
use crate::sum;
use ndarray::{Array1, Array2, ArrayView1, ArrayView2};

/// Where one pooling reads and writes inside a tile (all row-major).
pub(crate) struct PoolIo<'a, F> {
    /// Feature rows of the tile's sets, `[rows, d]`.
    pub h: &'a [F],
    pub d: usize,
    /// `t + 1` offsets into `h` (global offsets are fine: `offsets[0]` is subtracted).
    pub offsets: &'a [usize],
    /// The temperatures (softmax only).
    pub beta: &'a [F],
    /// Row stride and column of this pooling's block in the output matrix.
    pub stride: usize,
    pub col: usize,
    /// Factor of the mean (1 but where a network's [`SetNetwork::set_mean_scale`] says).
    ///
    /// [`SetNetwork::set_mean_scale`]: crate::SetNetwork::set_mean_scale
    pub mean_scale: f64,
}

impl<F: Scalar> PoolIo<'_, F> {
    fn rows(&self, s: usize) -> (usize, usize) {
        (self.offsets[s] - self.offsets[0], self.offsets[s + 1] - self.offsets[0])
    }
    fn n_sets(&self) -> usize {
        self.offsets.len() - 1
    }
    fn block(&self, s: usize) -> std::ops::Range<usize> {
        s * self.stride + self.col..s * self.stride + self.col + self.d
    }
}

impl Pooling {
    /// Forward: writes each set's pooled vector into `out`; for softmax, `w` (same size as
    /// `h`) receives the weights (normalised only with `keep_weights`, as the derivatives need
    /// them). `scratch` must hold `2 d` values: the f64 sums ([`crate::sum`]).
    #[inline(always)]
    pub(crate) fn forward_tile<F: Scalar>(
        self,
        io: &PoolIo<F>,
        out: &mut [F],
        w: &mut [F],
        scratch: &mut [f64],
        keep_weights: bool,
    ) {
        let d = io.d;
        for s in 0..io.n_sets() {
            let (r0, r1) = io.rows(s);
            let n = r1 - r0;
            let o = &mut out[io.block(s)];
            if n == 0 {
                o.fill(F::zero());
                continue;
            }
            let hs = &io.h[r0 * d..r1 * d];
            match self {
                Pooling::Mean | Pooling::Sum => {
                    let acc = &mut scratch[..d];
                    acc.fill(0.0);
                    for row in hs.chunks_exact(d) {
                        sum::add_row(acc, row);
                    }
                    let scale = if self == Pooling::Mean { io.mean_scale / n as f64 } else { 1.0 };
                    o.iter_mut().zip(acc.iter()).for_each(|(a, &s)| *a = F::cast_from(s * scale));
                }
                Pooling::Max => {
                    o.copy_from_slice(&hs[..d]);
                    for row in hs.chunks_exact(d).skip(1) {
                        o.iter_mut().zip(row).for_each(|(a, &b)| *a = a.max(b));
                    }
                }
                Pooling::Min => {
                    o.copy_from_slice(&hs[..d]);
                    for row in hs.chunks_exact(d).skip(1) {
                        o.iter_mut().zip(row).for_each(|(a, &b)| *a = if b < *a { b } else { *a });
                    }
                }
                Pooling::Softmax => {
                    let ws = &mut w[r0 * d..r1 * d];
                    let beta = &io.beta[..d];
                    // o holds max_i beta_j h_ij first (subtracted before exp: finite for any beta)
                    o.iter_mut().zip(beta).zip(&hs[..d]).for_each(|((a, &b), &h)| *a = b * h);
                    for row in hs.chunks_exact(d).skip(1) {
                        o.iter_mut().zip(beta).zip(row).for_each(|((a, &b), &h)| *a = a.max(b * h));
                    }
                    // one pass: unnormalised weights, their sum and the weighted sum (eq. 9)
                    let (total, num) = scratch[..2 * d].split_at_mut(d);
                    total.fill(0.0);
                    num.fill(0.0);
                    for (wr, hr) in ws.chunks_exact_mut(d).zip(hs.chunks_exact(d)) {
                        wr.iter_mut()
                            .zip(hr)
                            .zip(beta)
                            .zip(o.iter())
                            .for_each(|(((w, &h), &b), &z)| *w = b * h - z);
                        F::exp_in_place(wr);
                        total.iter_mut().zip(num.iter_mut()).zip(wr.iter()).zip(hr).for_each(
                            |(((s, n), &w), &h)| {
                                *s += w.as_f64();
                                *n += (w * h).as_f64();
                            },
                        );
                    }
                    o.iter_mut()
                        .zip(num.iter())
                        .zip(total.iter())
                        .for_each(|((a, &n), &s)| *a = F::cast_from(n / s));
                    if keep_weights {
                        // the normalised weights, each rounded once
                        for wr in ws.chunks_exact_mut(d) {
                            wr.iter_mut()
                                .zip(total.iter())
                                .for_each(|(w, &s)| *w = F::cast_from(w.as_f64() / s));
                        }
                    }
                }
            }
        }
    }

    /// Reverse mode: adds dL/dh into `dh` and (softmax) dL/dbeta into the f64 sums `dbeta`,
    /// given the pooled outputs `out` and the cotangents `g` (both laid out as in [`PoolIo`]).
    #[allow(
        clippy::too_many_arguments,
        reason = "the tile buffers of one pass stay separate borrows, so the compiler sees they \
            never alias"
    )]
    #[inline(always)]
    pub(crate) fn backward_tile<F: Scalar>(
        self,
        io: &PoolIo<F>,
        out: &[F],
        w: &[F],
        g: &[F],
        dh: &mut [F],
        dbeta: &mut [f64],
        scratch: &mut Vec<F>,
        overwrite: bool,
    ) {
        let d = io.d;
        // with `overwrite` the first pooling of a list writes dh instead of adding to it, which
        // saves clearing the buffer first
        for s in 0..io.n_sets() {
            let (r0, r1) = io.rows(s);
            let n = r1 - r0;
            if n == 0 {
                continue;
            }
            let gs = &g[io.block(s)];
            let hs = &io.h[r0 * d..r1 * d];
            let dhs = &mut dh[r0 * d..r1 * d];
            match self {
                Pooling::Mean | Pooling::Sum => {
                    let scale = match self {
                        // 1 / n rounded once in F, as ever, unless a mean scale is set
                        Pooling::Mean if io.mean_scale == 1.0 => F::one() / F::cast_from(n as f64),
                        Pooling::Mean => F::cast_from(io.mean_scale / n as f64),
                        _ => F::one(),
                    };
                    for row in dhs.chunks_exact_mut(d) {
                        row.iter_mut().zip(gs).for_each(|(a, &g)| {
                            *a = if overwrite { g * scale } else { *a + g * scale }
                        });
                    }
                }
                Pooling::Max | Pooling::Min => {
                    let m = &out[io.block(s)];
                    // scratch = the cotangent share of each tied extremum
                    tie_shares(hs, m, d, scratch);
                    let share = &mut scratch[..d];
                    share.iter_mut().zip(gs).for_each(|(c, &g)| *c *= g);
                    for (row, hr) in dhs.chunks_exact_mut(d).zip(hs.chunks_exact(d)) {
                        row.iter_mut().zip(hr).zip(m).zip(share.iter()).for_each(
                            |(((r, &h), &m), &g)| {
                                let v = if h == m { g } else { F::zero() };
                                *r = if overwrite { v } else { *r + v };
                            },
                        );
                    }
                }
                Pooling::Softmax => {
                    let m = &out[io.block(s)];
                    let ws = &w[r0 * d..r1 * d];
                    let beta = &io.beta[..d];
                    let dbeta = &mut dbeta[..d];
                    for ((row, hr), wr) in
                        dhs.chunks_exact_mut(d).zip(hs.chunks_exact(d)).zip(ws.chunks_exact(d))
                    {
                        row.iter_mut()
                            .zip(hr)
                            .zip(wr)
                            .zip(m)
                            .zip(gs)
                            .zip(beta)
                            .zip(dbeta.iter_mut())
                            .for_each(|((((((r, &h), &w), &m), &g), &b), db)| {
                                let c = h - m;
                                let gw = g * w;
                                let v = gw * (F::one() + b * c);
                                *r = if overwrite { v } else { *r + v };
                                *db += (gw * c * c).as_f64();
                            });
                    }
                }
            }
        }
    }

    /// Forward mode: writes the pooled tangent into `dout` (laid out as the output) from the
    /// feature tangent `dh` and (softmax) the temperature tangent `dbeta`.
    #[allow(
        clippy::too_many_arguments,
        reason = "the tile buffers of one pass stay separate borrows, so the compiler sees they \
            never alias"
    )]
    #[inline(always)]
    pub(crate) fn jvp_tile<F: Scalar>(
        self,
        io: &PoolIo<F>,
        out: &[F],
        w: &[F],
        dh: &[F],
        dbeta: &[F],
        dout: &mut [F],
        scratch: &mut Vec<F>,
        acc: &mut Vec<f64>,
    ) {
        let d = io.d;
        for s in 0..io.n_sets() {
            let (r0, r1) = io.rows(s);
            let n = r1 - r0;
            let o = &mut dout[io.block(s)];
            o.fill(F::zero());
            if n == 0 {
                continue;
            }
            let hs = &io.h[r0 * d..r1 * d];
            let dhs = &dh[r0 * d..r1 * d];
            let a = sum::zeros(acc, d);
            let mut scale = 1.0;
            match self {
                Pooling::Mean | Pooling::Sum => {
                    for row in dhs.chunks_exact(d) {
                        sum::add_row(a, row);
                    }
                    if self == Pooling::Mean {
                        scale = io.mean_scale / n as f64;
                    }
                }
                Pooling::Max | Pooling::Min => {
                    let m = &out[io.block(s)];
                    tie_shares(hs, m, d, scratch);
                    let share = &scratch[..d];
                    for (dr, hr) in dhs.chunks_exact(d).zip(hs.chunks_exact(d)) {
                        a.iter_mut().zip(dr).zip(hr).zip(m).zip(share).for_each(
                            |((((a, &t), &h), &m), &c)| {
                                *a += if h == m { (t * c).as_f64() } else { 0.0 };
                            },
                        );
                    }
                }
                Pooling::Softmax => {
                    let m = &out[io.block(s)];
                    let ws = &w[r0 * d..r1 * d];
                    let beta = &io.beta[..d];
                    let dbeta = &dbeta[..d];
                    for ((dr, hr), wr) in
                        dhs.chunks_exact(d).zip(hs.chunks_exact(d)).zip(ws.chunks_exact(d))
                    {
                        a.iter_mut().zip(dr).zip(hr).zip(wr).zip(m).zip(beta).zip(dbeta).for_each(
                            |((((((a, &t), &h), &w), &m), &b), &db)| {
                                let c = h - m;
                                *a += (w * (t * (F::one() + b * c) + db * c * c)).as_f64();
                            },
                        );
                    }
                }
            }
            o.iter_mut().zip(a.iter()).for_each(|(o, &a)| *o = F::cast_from(a * scale));
        }
    }
}

/// `scratch[j] = 1 / #{i : h_ij == m_j}`: the share of each tied extremum.
#[inline(always)]
fn tie_shares<F: Scalar>(hs: &[F], m: &[F], d: usize, scratch: &mut Vec<F>) {
    scratch.clear();
    scratch.resize(d, F::zero());
    let counts = &mut scratch[..d];
    for hr in hs.chunks_exact(d) {
        counts
            .iter_mut()
            .zip(hr)
            .zip(m)
            .for_each(|((c, &h), &m)| *c += if h == m { F::one() } else { F::zero() });
    }
    counts.iter_mut().for_each(|c| *c = F::one() / *c);
}

/// Checks a multi-pooling list: non-empty, no pooling twice.
fn check_beta<F: Scalar>(
    poolings: &[Pooling],
    d: usize,
    beta: Option<ArrayView1<F>>,
) -> Result<Vec<F>> {
    crate::spec::validate_poolings(poolings).map_err(Error::Spec)?;
    let needs = poolings.contains(&Pooling::Softmax);
    match (needs, beta) {
        (true, Some(b)) if b.len() == d => {
            let v: Vec<F> = b.iter().copied().collect();
            crate::error::check_finite("beta", &v)?;
            Ok(v)
        }
        (true, Some(b)) => {
            Err(Error::Shape { what: "beta".into(), expected: vec![d], found: vec![b.len()] })
        }
        (true, None) => Err(Error::Input("softmax pooling needs beta".into())),
        (false, _) => Ok(Vec::new()),
    }
}

fn io<'a, F: Scalar>(x: &'a SetBatch<F>, beta: &'a [F], k: usize, i: usize) -> PoolIo<'a, F> {
    PoolIo {
        h: x.as_slice(),
        d: x.dim(),
        offsets: x.offsets(),
        beta,
        stride: k * x.dim(),
        col: i * x.dim(),
        mean_scale: 1.0,
    }
}

/// The checked temperatures, the pooled outputs and the softmax weights of one batch: what
/// [`forward`], [`vjp`] and [`jvp`] all start from, computed once.
struct Pooled<F> {
    beta: Vec<F>,
    out: Vec<F>,
    w: Vec<F>,
}

/// Why pooling `p` of finite values `input` gave a non-finite result (for the error message;
/// the bound is the one the module documentation states).
pub(crate) fn overflow_reason<F: Scalar>(p: Pooling, input: &str) -> String {
    match p {
        Pooling::Softmax => {
            format!(
                "beta * {input} exceeds the range of {} (|beta_j * {input}_ij| must stay below \
                {:e})",
                F::NAME,
                F::max_value().as_f64()
            )
        }
        Pooling::Mean | Pooling::Sum => "the sum over the set overflows".into(),
        _ => format!("{input} overflows"),
    }
}

fn pool_all<F: Scalar>(
    poolings: &[Pooling],
    x: &SetBatch<F>,
    beta: Option<ArrayView1<F>>,
) -> Result<Pooled<F>> {
    let beta = check_beta(poolings, x.dim(), beta)?;
    let k = poolings.len();
    let mut out = vec![F::zero(); x.n_sets() * k * x.dim()];
    // at most one softmax per list (validated), so one weight buffer serves the list
    let mut w = vec![F::zero(); x.as_slice().len()];
    let mut scratch = vec![0.0; 2 * x.dim()];
    for (i, p) in poolings.iter().enumerate() {
        p.forward_tile(&io(x, &beta, k, i), &mut out, &mut w, &mut scratch, true);
    }
    if let Some(i) = out.iter().position(|v| !v.is_finite()) {
        let (d, col) = (x.dim(), i % (k * x.dim()));
        let (p, j) = (poolings[col / d], col % d);
        return Err(Error::Overflow(format!(
            "{p:?} pooling of set {}, feature {j}: {}",
            i / (k * d),
            overflow_reason::<F>(p, "x")
        )));
    }
    Ok(Pooled { beta, out, w })
}

/// Pools every set of `x`: output `[n_sets, poolings.len() * dim]`. `beta` (length `dim`) is
/// required when the list holds [`Pooling::Softmax`].
pub fn forward<F: Scalar>(
    poolings: &[Pooling],
    x: &SetBatch<F>,
    beta: Option<ArrayView1<F>>,
) -> Result<Array2<F>> {
    let out = pool_all(poolings, x, beta)?.out;
    Ok(Array2::from_shape_vec((x.n_sets(), poolings.len() * x.dim()), out).expect("shape"))
}

/// Reverse mode: given the cotangent of [`forward`]'s output, returns dL/dx (shaped like the
/// stacked rows) and, when softmax is in the list, dL/dbeta.
pub fn vjp<F: Scalar>(
    poolings: &[Pooling],
    x: &SetBatch<F>,
    beta: Option<ArrayView1<F>>,
    cotangent: ArrayView2<F>,
) -> Result<(Array2<F>, Option<Array1<F>>)> {
    let Pooled { beta, out, w } = pool_all(poolings, x, beta)?;
    let k = poolings.len();
    let shape = (x.n_sets(), k * x.dim());
    if cotangent.dim() != shape {
        return Err(Error::Shape {
            what: "pooling cotangent".into(),
            expected: vec![shape.0, shape.1],
            found: cotangent.shape().to_vec(),
        });
    }
    let g: Vec<F> = cotangent.iter().copied().collect();
    crate::error::check_finite("pooling cotangent", &g)?;
    let mut dx = vec![F::zero(); x.as_slice().len()];
    let mut db64 = vec![0.0; x.dim()];
    let mut scratch = Vec::new();
    for (i, p) in poolings.iter().enumerate() {
        p.backward_tile(&io(x, &beta, k, i), &out, &w, &g, &mut dx, &mut db64, &mut scratch, false);
    }
    let db: Vec<F> = db64.iter().map(|&v| F::cast_from(v)).collect();
    if dx.iter().chain(&db).any(|v| !v.is_finite()) {
        return Err(Error::Overflow(
            "the pooling's gradient overflows (cotangent too large for this float type)".into(),
        ));
    }
    let dx = Array2::from_shape_vec((x.n_rows(), x.dim()), dx).expect("shape");
    Ok((dx, poolings.contains(&Pooling::Softmax).then(|| Array1::from(db))))
}

/// Forward mode: the output tangent for an input tangent `dx` (shaped like the stacked rows)
/// and, for softmax, a temperature tangent `dbeta` (zero when `None`).
pub fn jvp<F: Scalar>(
    poolings: &[Pooling],
    x: &SetBatch<F>,
    beta: Option<ArrayView1<F>>,
    dx: ArrayView2<F>,
    dbeta: Option<ArrayView1<F>>,
) -> Result<Array2<F>> {
    let Pooled { beta, out, w } = pool_all(poolings, x, beta)?;
    if dx.dim() != (x.n_rows(), x.dim()) {
        return Err(Error::Shape {
            what: "pooling input tangent".into(),
            expected: vec![x.n_rows(), x.dim()],
            found: dx.shape().to_vec(),
        });
    }
    let dbeta: Vec<F> = match dbeta {
        Some(b) if b.len() == x.dim() => b.iter().copied().collect(),
        Some(b) => {
            return Err(Error::Shape {
                what: "beta tangent".into(),
                expected: vec![x.dim()],
                found: vec![b.len()],
            })
        }
        None => vec![F::zero(); x.dim()],
    };
    crate::error::check_finite("beta tangent", &dbeta)?;
    let k = poolings.len();
    let dxs: Vec<F> = dx.iter().copied().collect();
    crate::error::check_finite("pooling input tangent", &dxs)?;
    let mut dout = vec![F::zero(); out.len()];
    let (mut scratch, mut acc) = (Vec::new(), Vec::new());
    for (i, p) in poolings.iter().enumerate() {
        p.jvp_tile(&io(x, &beta, k, i), &out, &w, &dxs, &dbeta, &mut dout, &mut scratch, &mut acc);
    }
    if dout.iter().any(|v| !v.is_finite()) {
        return Err(Error::Overflow(
            "the pooling's tangent overflows (tangent too large for this float type)".into(),
        ));
    }
    Ok(Array2::from_shape_vec((x.n_sets(), k * x.dim()), dout).expect("shape"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::array;

    #[test]
    fn ties_split_the_gradient_evenly() {
        let x = SetBatch::new(array![[2.0f64, 1.0], [2.0, 0.0], [2.0, 1.0]], vec![0, 3]).unwrap();
        let (dx, _) = vjp(&[Pooling::Max], &x, None, array![[3.0, 1.0]].view()).unwrap();
        assert_eq!(dx, array![[1.0, 0.5], [1.0, 0.0], [1.0, 0.5]]);
        let (dx, _) = vjp(&[Pooling::Min], &x, None, array![[3.0, 1.0]].view()).unwrap();
        assert_eq!(dx, array![[1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]);
        let t =
            jvp(&[Pooling::Max], &x, None, array![[1.0, 4.0], [2.0, 5.0], [6.0, 8.0]].view(), None)
                .unwrap();
        assert_eq!(t, array![[3.0, 6.0]]);
    }

    #[test]
    fn softmax_is_finite_for_huge_temperatures() {
        let x =
            SetBatch::new(array![[-3.0f32, 0.5], [2.0, 0.25], [1.0, -1.0]], vec![0, 3]).unwrap();
        for b in [1e4f32, -1e4] {
            let beta = array![b, b];
            let y = forward(&[Pooling::Softmax], &x, Some(beta.view())).unwrap();
            let expect = if b > 0.0 { [2.0, 0.5] } else { [-3.0, -1.0] };
            assert_eq!(y.as_slice().unwrap(), &expect);
            let (dx, db) =
                vjp(&[Pooling::Softmax], &x, Some(beta.view()), array![[1.0, 1.0]].view()).unwrap();
            assert!(dx.iter().chain(db.unwrap().iter()).all(|v| v.is_finite()));
        }
    }

    #[test]
    fn list_errors_are_named() {
        let x = SetBatch::new(array![[1.0f64]], vec![0, 1]).unwrap();
        let e = forward(&[Pooling::Mean, Pooling::Mean], &x, None).unwrap_err().to_string();
        assert!(e.contains("pooling mean is listed twice"), "{e}");
        let e = forward(&[Pooling::Softmax], &x, None).unwrap_err().to_string();
        assert!(e.contains("softmax pooling needs beta"), "{e}");
        let e = forward(&[Pooling::Softmax], &x, Some(array![1.0, 2.0].view()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("beta: expected shape [1], found [2]"), "{e}");
    }
}
