//! Dense layers, activations and initialisers, each with forward, VJP and JVP.
//!
//! A dense layer computes `y = act(x · Wᵀ + b)` for a row-major batch `x` of shape
//! `[n, in]`; `weight` has PyTorch's shape `[out, in]`, so a saved model loads into
//! `torch.nn.Linear` unchanged.
//!
//! ```
//! use dme::layer::Dense;
//! use dme::Activation;
//! use ndarray::array;
//! let w = array![[1.0, -1.0], [0.5, 2.0]];
//! let b = array![0.0, -1.0];
//! let dense = Dense::new(w.view(), b.view(), Activation::Relu)?;
//! let y = dense.forward(array![[2.0, 1.0]].view())?;
//! assert_eq!(y, array![[1.0, 2.0]]);
//! # Ok::<(), dme::Error>(())
//! ```
//!
//! Derivatives are taken from the layer's *output* `y` (relu: `y > 0`; leaky relu: `y > 0`
//! gives 1, else the slope; tanh: `1 - y²`; elu: `y > 0` gives 1, else `y + alpha`), so a
//! forward pass stores one array per layer. At a kink (pre-activation exactly 0) the
//! derivative used is the left one.

use crate::error::{Error, Result};
use crate::kernel::{matmul, matmul_rows, Strides};
use crate::scalar::Scalar;
use crate::spec::Activation;
use ndarray::{Array1, Array2, ArrayView1, ArrayView2};

// The arithmetic of the activations; the enum itself and its parsing are in `crate::spec`.
impl Activation {
    /// Applies the activation in place.
    #[inline(always)]
    pub fn apply<F: Scalar>(self, xs: &mut [F]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => xs.iter_mut().for_each(|v| *v = v.max(F::zero())),
            Activation::LeakyRelu(s) => {
                let s = F::cast_from(s);
                // arithmetic, not a branch: LLVM turns the branch into masked stores, which
                // are microcoded and slow on AMD cores
                xs.iter_mut().for_each(|v| *v = v.max(F::zero()) + s * v.min(F::zero()));
            }
            Activation::Tanh => tanh_in_place(xs),
            Activation::Elu(a) => {
                let a = F::cast_from(a);
                xs.iter_mut().for_each(|v| *v = if *v > F::zero() { *v } else { a * v.exp_m1() });
            }
        }
    }

    /// Multiplies `d` by the derivative at the points whose outputs are `y`.
    #[inline(always)]
    pub fn scale_by_derivative<F: Scalar>(self, y: &[F], d: &mut [F]) {
        debug_assert_eq!(y.len(), d.len());
        match self {
            Activation::Identity => {}
            Activation::Relu => {
                d.iter_mut().zip(y).for_each(|(d, &y)| *d *= step(y, F::one(), F::zero()))
            }
            Activation::LeakyRelu(s) => {
                let s = F::cast_from(s);
                d.iter_mut().zip(y).for_each(|(d, &y)| *d *= step(y, F::one(), s));
            }
            Activation::Tanh => d.iter_mut().zip(y).for_each(|(d, &y)| *d *= F::one() - y * y),
            Activation::Elu(a) => {
                let a = F::cast_from(a);
                d.iter_mut()
                    .zip(y)
                    .for_each(|(d, &y)| *d = if y > F::zero() { *d } else { *d * (y + a) });
            }
        }
    }

    /// Adds the bias row to every row of `y` and applies the activation, in one pass.
    #[inline(always)]
    pub(crate) fn bias_apply<F: Scalar>(self, y: &mut [F], bias: &[F]) {
        let d = bias.len();
        if d == 0 {
            return;
        }
        for row in y.chunks_exact_mut(d) {
            row.iter_mut().zip(bias).for_each(|(v, &b)| *v += b);
            self.apply(row);
        }
    }
}

/// `hi` where `y > 0`, else `lo`, as a select of values rather than a conditional store.
#[inline(always)]
fn step<F: Scalar>(y: F, hi: F, lo: F) -> F {
    if y > F::zero() {
        hi
    } else {
        lo
    }
}

/// `tanh` through the vectorised exp: `(1 - e) / (1 + e)` with `e = exp(-2|x|)`, and below
/// `|x| = 1/16` (where that cancels) its Taylor series to x¹³ (within 16 ulp of libm in f64, 8
/// in f32). libm's scalar `tanhf` was half the time of a tanh MLP's training step.
fn tanh_in_place<F: Scalar>(xs: &mut [F]) {
    const CHUNK: usize = 64;
    let c = |x: f64| F::cast_from(x);
    let (small, limit, two, one) = (c(0.0625), c(20.0), c(2.0), F::one());
    let (c3, c5, c7, c9, c11, c13) = (
        c(-1.0 / 3.0),
        c(2.0 / 15.0),
        c(-17.0 / 315.0),
        c(62.0 / 2835.0),
        c(-1382.0 / 155_925.0),
        c(21_844.0 / 6_081_075.0),
    );
    let mut e = [F::zero(); CHUNK];
    for chunk in xs.chunks_mut(CHUNK) {
        let e = &mut e[..chunk.len()];
        for (ei, &x) in e.iter_mut().zip(chunk.iter()) {
            *ei = -two * x.abs().min(limit);
        }
        F::exp_in_place(e);
        for (x, &ei) in chunk.iter_mut().zip(e.iter()) {
            let a = x.abs();
            let a2 = a * a;
            let series =
                a * (one + a2 * (c3 + a2 * (c5 + a2 * (c7 + a2 * (c9 + a2 * (c11 + a2 * c13))))));
            let t = if a < small { series } else { (one - ei) / (one + ei) };
            *x = if *x < F::zero() {
                -t
            } else if *x >= F::zero() {
                t
            } else {
                *x
            };
        }
    }
}

/// The inference path's weights: every weight transposed (`[in, out]`, at the weights'
/// offsets in the flat buffer), and the largest row count the allocation-free kernel takes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FastWeights<'a, F> {
    pub wt: &'a [F],
    pub max_rows: usize,
}

/// Where one dense layer's weight and bias sit in a flat parameter buffer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DenseSlot {
    pub weight: usize,
    pub bias: usize,
    pub din: usize,
    pub dout: usize,
    pub act: Activation,
}

impl DenseSlot {
    pub fn weight<'a, F>(&self, p: &'a [F]) -> &'a [F] {
        &p[self.weight..self.weight + self.din * self.dout]
    }
    pub fn bias<'a, F>(&self, p: &'a [F]) -> &'a [F] {
        &p[self.bias..self.bias + self.dout]
    }

    /// `y = act(x Wᵀ + b)` for `n` rows; `y` is resized (keeping its allocation). With `fast`,
    /// products of up to `fast.max_rows` rows run in the allocation-free kernel; larger ones,
    /// and all without `fast`, in `gemm`.
    #[inline(always)]
    pub fn forward<F: Scalar>(
        &self,
        p: &[F],
        fast: Option<FastWeights<'_, F>>,
        x: &[F],
        n: usize,
        y: &mut Vec<F>,
    ) {
        y.resize(n * self.dout, F::zero());
        match fast {
            Some(f) if n <= f.max_rows => {
                matmul_rows(n, self.dout, self.din, x, self.weight(f.wt), y)
            }
            _ => matmul(
                n,
                self.dout,
                self.din,
                x,
                Strides::rows(self.din),
                self.weight(p),
                Strides::transposed(self.din),
                y,
                self.dout,
                false,
            ),
        }
        self.act.bias_apply(y, self.bias(p));
    }

    /// Writes this layer's weight transposed (`[in, out]`) into `wt` at the weight's offset.
    pub fn write_transposed<F: Scalar>(&self, p: &[F], wt: &mut [F]) {
        let w = self.weight(p);
        let t = &mut wt[self.weight..self.weight + self.din * self.dout];
        for o in 0..self.dout {
            for i in 0..self.din {
                t[i * self.dout + o] = w[o * self.din + i];
            }
        }
    }

    /// Reverse mode. On entry `dy` holds dL/dy; on exit dL/d(pre-activation). Accumulates
    /// dL/dW and dL/db into `grad` (at the layer's offsets) and writes dL/dx into `dx`; `acc`
    /// is scratch for the bias sums ([`crate::sum`]).
    #[allow(
        clippy::too_many_arguments,
        reason = "a layer's parameters, input, output, tangents and accumulators, separate borrows \
            in the hot path"
    )]
    #[inline(always)]
    pub fn backward<F: Scalar>(
        &self,
        p: &[F],
        x: &[F],
        y: &[F],
        dy: &mut [F],
        n: usize,
        grad: &mut [F],
        dx: Option<&mut Vec<F>>,
        acc: &mut Vec<f64>,
    ) {
        let (din, dout) = (self.din, self.dout);
        // one pass: dpre = dy ⊙ act'(y), and its column sums are dL/db
        let gb = crate::sum::zeros(acc, dout);
        for (row, yr) in dy.chunks_exact_mut(dout).zip(y.chunks_exact(dout)) {
            self.act.scale_by_derivative(yr, row);
            crate::sum::add_row(gb, row);
        }
        crate::sum::add_rounded(&mut grad[self.bias..self.bias + dout], gb);
        // dW [out, in] += dpreᵀ [out, n] · x [n, in]
        matmul(
            dout,
            din,
            n,
            dy,
            Strides::transposed(dout),
            x,
            Strides::rows(din),
            &mut grad[self.weight..self.weight + dout * din],
            din,
            true,
        );
        if let Some(dx) = dx {
            dx.resize(n * din, F::zero());
            matmul(
                n,
                din,
                dout,
                dy,
                Strides::rows(dout),
                self.weight(p),
                Strides::rows(din),
                dx,
                din,
                false,
            );
        }
    }

    /// Forward mode: `dy = act'(·) ⊙ (dx Wᵀ + x dWᵀ + db)` with the parameter tangent `tp`
    /// (a whole flat tangent buffer) and an optional input tangent `dx`.
    #[allow(
        clippy::too_many_arguments,
        reason = "a layer's parameters, input, output, tangents and accumulators, separate borrows \
            in the hot path"
    )]
    #[inline(always)]
    pub fn jvp<F: Scalar>(
        &self,
        p: &[F],
        tp: &[F],
        x: &[F],
        y: &[F],
        dx: Option<&[F]>,
        n: usize,
        dy: &mut Vec<F>,
    ) {
        let (din, dout) = (self.din, self.dout);
        dy.resize(n * dout, F::zero());
        matmul(
            n,
            dout,
            din,
            x,
            Strides::rows(din),
            self.weight(tp),
            Strides::transposed(din),
            dy,
            dout,
            false,
        );
        if let Some(dx) = dx {
            matmul(
                n,
                dout,
                din,
                dx,
                Strides::rows(din),
                self.weight(p),
                Strides::transposed(din),
                dy,
                dout,
                true,
            );
        }
        Activation::Identity.bias_apply(dy, self.bias(tp));
        self.act.scale_by_derivative(y, dy);
    }
}

/// A dense layer over borrowed weights: the per-layer API (the networks keep their parameters
/// in one flat buffer and use the same kernels).
#[derive(Clone, Debug)]
pub struct Dense<'a, F> {
    weight: ArrayView2<'a, F>,
    bias: ArrayView1<'a, F>,
    activation: Activation,
}

/// Gradients of a dense layer (VJP output).
#[derive(Clone, Debug, PartialEq)]
pub struct DenseGrads<F> {
    /// dL/dx, `[n, in]`.
    pub x: Array2<F>,
    /// dL/dW, `[out, in]`.
    pub weight: Array2<F>,
    /// dL/db, `[out]`.
    pub bias: Array1<F>,
}

impl<'a, F: Scalar> Dense<'a, F> {
    /// Checks that `bias` has `weight.nrows()` entries.
    pub fn new(
        weight: ArrayView2<'a, F>,
        bias: ArrayView1<'a, F>,
        activation: Activation,
    ) -> Result<Self> {
        if bias.len() != weight.nrows() {
            return Err(Error::Shape {
                what: "dense bias".into(),
                expected: vec![weight.nrows()],
                found: vec![bias.len()],
            });
        }
        Ok(Dense { weight, bias, activation })
    }
    fn slot(&self) -> (DenseSlot, Vec<F>) {
        let (dout, din) = self.weight.dim();
        let mut p: Vec<F> = self.weight.iter().copied().collect();
        p.extend(self.bias.iter().copied());
        (DenseSlot { weight: 0, bias: dout * din, din, dout, act: self.activation }, p)
    }
    fn check_x(&self, what: &str, x: &ArrayView2<F>, n: usize) -> Result<Vec<F>> {
        if x.dim() != (n, self.weight.ncols()) {
            return Err(Error::Shape {
                what: what.into(),
                expected: vec![n, self.weight.ncols()],
                found: x.shape().to_vec(),
            });
        }
        Ok(x.iter().copied().collect())
    }
    /// `act(x Wᵀ + b)`.
    pub fn forward(&self, x: ArrayView2<F>) -> Result<Array2<F>> {
        let n = x.nrows();
        let xs = self.check_x("dense input", &x, n)?;
        let (slot, p) = self.slot();
        let mut y = Vec::new();
        slot.forward(&p, None, &xs, n, &mut y);
        Ok(Array2::from_shape_vec((n, slot.dout), y).expect("shape"))
    }
    /// Reverse mode: given the input `x`, the output `y` of [`Dense::forward`] and the output
    /// cotangent `dy`, the gradients with respect to `x`, the weight and the bias.
    pub fn vjp(
        &self,
        x: ArrayView2<F>,
        y: ArrayView2<F>,
        dy: ArrayView2<F>,
    ) -> Result<DenseGrads<F>> {
        let n = x.nrows();
        let xs = self.check_x("dense input", &x, n)?;
        let (slot, p) = self.slot();
        let want = [n, slot.dout];
        for (what, a) in [("dense output", &y), ("dense output cotangent", &dy)] {
            if a.shape() != want {
                return Err(Error::Shape {
                    what: what.into(),
                    expected: want.to_vec(),
                    found: a.shape().to_vec(),
                });
            }
        }
        let ys: Vec<F> = y.iter().copied().collect();
        let mut d: Vec<F> = dy.iter().copied().collect();
        let mut g = vec![F::zero(); p.len()];
        let mut dx = Vec::new();
        slot.backward(&p, &xs, &ys, &mut d, n, &mut g, Some(&mut dx), &mut Vec::new());
        let bias = Array1::from(g.split_off(slot.bias));
        Ok(DenseGrads {
            x: Array2::from_shape_vec((n, slot.din), dx).expect("shape"),
            weight: Array2::from_shape_vec((slot.dout, slot.din), g).expect("shape"),
            bias,
        })
    }
    /// Forward mode: the output tangent for tangents of the input, weight and bias.
    pub fn jvp(
        &self,
        x: ArrayView2<F>,
        y: ArrayView2<F>,
        dx: ArrayView2<F>,
        dweight: ArrayView2<F>,
        dbias: ArrayView1<F>,
    ) -> Result<Array2<F>> {
        let n = x.nrows();
        let xs = self.check_x("dense input", &x, n)?;
        let dxs = self.check_x("dense input tangent", &dx, n)?;
        let (slot, p) = self.slot();
        if dweight.dim() != self.weight.dim() || dbias.len() != slot.dout {
            return Err(Error::Shape {
                what: "dense parameter tangent".into(),
                expected: vec![slot.dout, slot.din],
                found: dweight.shape().to_vec(),
            });
        }
        let mut tp: Vec<F> = dweight.iter().copied().collect();
        tp.extend(dbias.iter().copied());
        let ys: Vec<F> = y.iter().copied().collect();
        if ys.len() != n * slot.dout {
            return Err(Error::Shape {
                what: "dense output".into(),
                expected: vec![n, slot.dout],
                found: y.shape().to_vec(),
            });
        }
        let mut dy = Vec::new();
        slot.jvp(&p, &tp, &xs, &ys, Some(&dxs), n, &mut dy);
        Ok(Array2::from_shape_vec((n, slot.dout), dy).expect("shape"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Init;
    use rand::SeedableRng;

    #[test]
    fn parse_and_print_round_trip() {
        for s in ["identity", "relu", "tanh", "leaky_relu(0.2)", "elu(1)"] {
            let a: Activation = s.parse().unwrap();
            assert_eq!(a.to_string().parse::<Activation>().unwrap(), a);
        }
        assert_eq!("leaky_relu".parse::<Activation>().unwrap(), Activation::LeakyRelu(0.2));
        let e = "leaky_relu(-1)".parse::<Activation>().unwrap_err().to_string();
        assert!(e.contains("slope must be in [0, 1]"), "{e}");
        let e = "swish".parse::<Activation>().unwrap_err().to_string();
        assert!(e.contains("expected identity, relu"), "{e}");
        assert_eq!("normc(0.01)".parse::<Init>().unwrap(), Init::NormalizedColumns(0.01));
        assert!("normc(x)".parse::<Init>().unwrap_err().to_string().contains("is not a number"));
    }

    #[test]
    fn initialisers_have_their_defining_property() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut w = Array2::<f64>::zeros((4, 7));
        Init::NormalizedColumns(0.5).fill(w.view_mut(), &mut rng);
        for r in w.rows() {
            assert!((r.dot(&r).sqrt() - 0.5).abs() < 1e-12);
        }
        for (o, i) in [(4, 7), (7, 4), (5, 5)] {
            let mut w = Array2::<f64>::zeros((o, i));
            Init::Orthogonal(2.0).fill(w.view_mut(), &mut rng);
            let g = if o <= i { w.dot(&w.t()) } else { w.t().dot(&w) };
            let eye = Array2::<f64>::eye(o.min(i)) * 4.0;
            assert!((g - eye).iter().all(|x| x.abs() < 1e-10));
        }
        Init::Xavier.fill(w.view_mut(), &mut rng);
        let a = (6.0f64 / 11.0).sqrt();
        assert!(w.iter().all(|x| x.abs() <= a));
    }
}
