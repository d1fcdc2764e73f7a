//! Integer inference: post-training quantisation of a [`SetNetwork`] into int8 weights and
//! activations with int32 accumulators, and an integer-only forward pass, the reference that
//! exported C code ([`QuantizedNetwork::to_c`]) reproduces bit for bit.
//!
//! For a dense layer `y = act(W x + b)` with real `x ≈ s_x q_x`:
//! - weights are int8, symmetric per output channel: `W[o, i] ≈ s_w[o] q_w[o, i]`,
//!   `s_w[o] = max_i |W[o, i]| / 127`;
//! - activations are int8, symmetric per tensor, `s = max |value| / 127` over recorded inputs
//!   (the calibration);
//! - `acc[o] = q_b[o] + Σ_i q_w[o, i] q_x[i]` in int32, with the bias `q_b[o] = round(b[o] /
//!   (s_x s_w[o]))`;
//! - the accumulator is requantised to the output scale in fixed point ([`Requant`]):
//!   `q_y[o] = sat8(acc[o] · s_x s_w[o] / s_y)`; relu keeps the non-negative accumulators and
//!   leaky relu uses a second multiplier, `slope` times the first, for the negative ones.
//!
//! Poolings run in integers on the int8 features phi (each set row streamed through phi one
//! at a time): max and min keep the running extreme, mean the int32 sum divided by the count
//! (rounded half away from zero), sum the int32 sum requantised. An empty set pools to zeros,
//! as in dme. Softmax pooling has no integer form here and is refused with an error naming the
//! set. The concatenation has one scale; a set's last phi layer writes straight into it, except
//! for sets pooled by sum, whose features keep their own scale and are requantised after pooling.
//!
//! ```
//! use dme::{quant::QuantizedNetwork, NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
//! use ndarray::array;
//! use rand::SeedableRng;
//! let spec: SetNetworkSpec = toml::from_str(
//!     r#"
//!     [[sets]]
//!     name = "agents"
//!     input_dim = 2
//!     phi = [16]
//!     pooling = ["mean", "max"]
//!     [head]
//!     widths = [16]
//!     output_dim = 2
//! "#,
//! )
//! .unwrap();
//! let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(7))?;
//! let x = NetworkInput::new(
//!     vec![(
//!         "agents",
//!         SetBatch::new(array![[0.1, 0.2], [0.3, -0.4], [0.5, 0.0]], vec![0, 2, 3])?,
//!     )],
//!     None,
//! )?;
//! let q = QuantizedNetwork::quantize(&net, std::slice::from_ref(&x))?;
//! let (real, int) = (net.forward(&x)?, q.forward_f32(&x)?);
//! assert!((&real - &int)
//!     .iter()
//!     .all(|e| e.abs() < 0.05 * real.iter().fold(0.0f32, |m, v| m.max(v.abs()))));
//! # Ok::<(), dme::Error>(())
//! ```

mod c;
mod calibrate;
mod forward;
mod requant;

pub use c::{CSource, TargetLimits, ATMEGA328P, HOST};
pub use forward::{IntInput, IntSets};
pub use requant::{mean_of, quantize, Requant, MAX_MULTIPLIER, MIN_MULTIPLIER_BITS, Q_MAX};

use crate::error::{Error, Result};
use crate::network::{NetworkInput, SetNetwork};
use crate::spec::{Activation, Pooling};
use calibrate::{FloatNet, Ranges};
use requant::{scale_of, RequantError};

/// Most rows of one set the integer path takes (its sums then fit int16 on a microcontroller).
pub const MAX_ROWS: usize = 255;

/// The activation of an integer layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IntActivation {
    /// `y = requant(acc)`.
    Identity,
    /// `y = 0` for `acc < 0`, else `requant(acc)`.
    Relu,
    /// `y = requant_neg(acc)` for `acc < 0`, else `requant(acc)`.
    LeakyRelu,
}

impl IntActivation {
    /// The integer form of layer `layer`'s activation; an error for one without (tanh, elu).
    fn of(layer: &str, act: Activation) -> Result<Self> {
        match act {
            Activation::Identity => Ok(IntActivation::Identity),
            Activation::Relu | Activation::LeakyRelu(0.0) => Ok(IntActivation::Relu),
            Activation::LeakyRelu(_) => Ok(IntActivation::LeakyRelu),
            a => Err(refuse(
                layer,
                format!(
                    "its activation {a} has no integer form (identity, relu and leaky_relu have)"
                ),
            )),
        }
    }
}

/// One int8 dense layer.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantDense {
    /// The float layer's name, `agents.phi.0` or `head.1`.
    pub name: String,
    /// Input width.
    pub din: usize,
    /// Output width.
    pub dout: usize,
    /// `[dout, din]`, row-major.
    pub weights: Vec<i8>,
    /// `dout` int32 biases at scale `s_x s_w[o]`.
    pub bias: Vec<i32>,
    /// Per output channel, the requantisation of non-negative (or all) accumulators.
    pub requant: Vec<Requant>,
    /// Per output channel, the requantisation of negative accumulators (leaky relu only).
    pub requant_neg: Vec<Requant>,
    /// The activation.
    pub act: IntActivation,
    /// Scale of the input.
    pub in_scale: f64,
    /// Scale of every output channel's weights.
    pub weight_scales: Vec<f64>,
    /// Scale of the output.
    pub out_scale: f64,
    /// Per output channel, the largest accumulator magnitude any int8 input can produce.
    pub max_acc: Vec<u64>,
}

impl QuantDense {
    /// `act(W x + b)` in integers (the reference of the exported C code).
    pub fn forward(&self, x: &[i8], y: &mut [i8]) {
        for (o, y) in y.iter_mut().enumerate() {
            let w = &self.weights[o * self.din..(o + 1) * self.din];
            let acc = w.iter().zip(x).fold(self.bias[o], |a, (&w, &x)| a + w as i32 * x as i32);
            *y = match self.act {
                IntActivation::Relu if acc < 0 => 0,
                IntActivation::LeakyRelu if acc < 0 => self.requant_neg[o].apply(acc),
                _ => self.requant[o].apply(acc),
            };
        }
    }
}

/// One set input: its phi layers and poolings.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantSet {
    /// The set's name.
    pub name: String,
    /// Row width.
    pub din: usize,
    /// Scale of the input rows.
    pub in_scale: f64,
    /// The phi layers (may be none: the rows are pooled as they are).
    pub layers: Vec<QuantDense>,
    /// The poolings, in the concatenation's order.
    pub poolings: Vec<Pooling>,
    /// Width of phi's output.
    pub d_phi: usize,
    /// Where its first pooled feature sits in the concatenation.
    pub col: usize,
    /// Per pooling, the requantisation of its output into the concatenation's scale: `None`
    /// when phi writes at that scale already (sets without sum pooling).
    pub pool_requant: Vec<Option<Requant>>,
}

/// The flat input and its MLP.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantFlat {
    /// Input width.
    pub din: usize,
    /// Scale of the input.
    pub in_scale: f64,
    /// Its layers (none: the input enters the concatenation at the concatenation's scale).
    pub layers: Vec<QuantDense>,
    /// Where its output sits in the concatenation.
    pub col: usize,
}

/// A [`SetNetwork`] in int8 (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct QuantizedNetwork {
    sets: Vec<QuantSet>,
    flat: Option<QuantFlat>,
    head: Vec<QuantDense>,
    concat_dim: usize,
    concat_scale: f64,
    output_dim: usize,
    output_scale: f64,
}

fn refuse(layer: &str, reason: String) -> Error {
    Error::Quantize { layer: layer.to_string(), reason }
}

impl QuantizedNetwork {
    /// Quantises `net`, its activation scales calibrated on the `calibration` inputs (recorded
    /// observations, say; at least one sample). Errors, each naming the layer or set and the
    /// figure: a softmax pooling, an activation other than identity, relu and leaky relu, a
    /// mean scale other than 1, a bias beyond int32, accumulators that can leave int32, or a
    /// requantisation multiplier with fewer than [`MIN_MULTIPLIER_BITS`] bits.
    pub fn quantize(net: &SetNetwork<f32>, calibration: &[NetworkInput<f32>]) -> Result<Self> {
        let float = FloatNet::of(net)?;
        if calibration.iter().map(|c| c.batch_size()).sum::<usize>() == 0 {
            return Err(Error::Input("quantize: the calibration holds no sample".into()));
        }
        let mut ranges = Ranges::new(&float);
        for input in calibration {
            float.record(input, &mut ranges)?;
        }
        let concat_scale = scale_of(ranges.concat);
        let mut sets = Vec::new();
        for (k, s) in float.sets.iter().enumerate() {
            let has_sum = s.poolings.contains(&Pooling::Sum);
            // the rows' scale: the concatenation's when they are pooled as they are
            let in_scale = if s.layers.is_empty() && !has_sum {
                concat_scale
            } else {
                scale_of(ranges.set_inputs[k])
            };
            let mut scale = in_scale;
            let mut layers = Vec::new();
            for (l, d) in s.layers.iter().enumerate() {
                let last = l + 1 == s.layers.len();
                let out =
                    if last && !has_sum { concat_scale } else { scale_of(ranges.set_layers[k][l]) };
                layers.push(d.quantize(scale, out)?);
                scale = out;
            }
            let pool_requant = s
                .poolings
                .iter()
                .map(|&p| {
                    if !has_sum {
                        return Ok(None);
                    }
                    let max_acc = if p == Pooling::Sum {
                        Q_MAX as u64 * MAX_ROWS as u64
                    } else {
                        Q_MAX as u64
                    };
                    Requant::choose(scale / concat_scale, max_acc)
                        .map(Some)
                        .map_err(|e| requant_error(&format!("{} {p} pooling", s.name), e))
                })
                .collect::<Result<_>>()?;
            sets.push(QuantSet {
                name: s.name.clone(),
                din: s.din,
                in_scale,
                layers,
                poolings: s.poolings.clone(),
                d_phi: s.d_phi,
                col: s.col,
                pool_requant,
            });
        }
        let flat = match &float.flat {
            Some(f) => {
                let in_scale =
                    if f.layers.is_empty() { concat_scale } else { scale_of(ranges.flat_input) };
                let mut scale = in_scale;
                let mut layers = Vec::new();
                for (l, d) in f.layers.iter().enumerate() {
                    let out = if l + 1 == f.layers.len() {
                        concat_scale
                    } else {
                        scale_of(ranges.flat_layers[l])
                    };
                    layers.push(d.quantize(scale, out)?);
                    scale = out;
                }
                Some(QuantFlat { din: f.din, in_scale, layers, col: f.col })
            }
            None => None,
        };
        let mut head = Vec::new();
        let mut scale = concat_scale;
        for (l, d) in float.head.iter().enumerate() {
            let out = scale_of(ranges.head_layers[l]);
            head.push(d.quantize(scale, out)?);
            scale = out;
        }
        Ok(QuantizedNetwork {
            sets,
            flat,
            head,
            concat_dim: float.concat_dim,
            concat_scale,
            output_dim: net.output_dim(),
            output_scale: scale,
        })
    }

    /// The set inputs.
    pub fn sets(&self) -> &[QuantSet] {
        &self.sets
    }
    /// The flat input.
    pub fn flat(&self) -> Option<&QuantFlat> {
        self.flat.as_ref()
    }
    /// The head's layers, the output layer last.
    pub fn head(&self) -> &[QuantDense] {
        &self.head
    }
    /// Width of the concatenation.
    pub fn concat_dim(&self) -> usize {
        self.concat_dim
    }
    /// Scale of the concatenation.
    pub fn concat_scale(&self) -> f64 {
        self.concat_scale
    }
    /// Width of the output.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }
    /// Scale of the output: the real output is `output_scale * q`.
    pub fn output_scale(&self) -> f64 {
        self.output_scale
    }
    /// Every dense layer, in the order they run.
    pub fn layers(&self) -> impl Iterator<Item = &QuantDense> {
        self.sets
            .iter()
            .flat_map(|s| &s.layers)
            .chain(self.flat.iter().flat_map(|f| &f.layers))
            .chain(&self.head)
    }

    /// The network's output for real inputs: quantised, run in integers, scaled back.
    pub fn forward_f32(&self, input: &NetworkInput<f32>) -> Result<ndarray::Array2<f32>> {
        let q = self.forward(&self.quantize_input(input)?)?;
        Ok(q.mapv(|v| (v as f64 * self.output_scale) as f32))
    }
}

fn requant_error(what: &str, e: RequantError) -> Error {
    match e {
        RequantError::TooLarge => refuse(
            what,
            format!(
                "its factor has no requantisation multiplier of at most {MAX_MULTIPLIER} whose \
                products with the accumulators it can get fit int32"
            ),
        ),
        RequantError::TooFewBits(b) => refuse(
            what,
            format!(
                "its requantisation multiplier has {b} bits, fewer than the {MIN_MULTIPLIER_BITS} \
                    that keep it within 2^-8 of its factor"
            ),
        ),
    }
}

impl calibrate::FloatDense {
    /// The int8 form of this layer between the given input and output scales.
    fn quantize(&self, in_scale: f64, out_scale: f64) -> Result<QuantDense> {
        let act = IntActivation::of(&self.name, self.act)?;
        let (din, dout) = (self.din, self.dout);
        let mut weights = Vec::with_capacity(din * dout);
        let (mut bias, mut requant, mut requant_neg, mut weight_scales, mut max_acc) =
            (vec![], vec![], vec![], vec![], vec![]);
        for o in 0..dout {
            let row = &self.w[o * din..(o + 1) * din];
            let sw = scale_of(row.iter().fold(0.0f64, |m, &v| m.max((v as f64).abs())));
            let q: Vec<i8> = row.iter().map(|&v| quantize(v, sw)).collect();
            let b = (self.b[o] as f64 / (in_scale * sw)).round();
            if b.abs() > i32::MAX as f64 {
                return Err(refuse(
                    &self.name,
                    format!(
                        "the bias of output {o} is {b:.3e} in int32 units (bias {} / scale \
                            {:.3e}): beyond int32",
                        self.b[o],
                        in_scale * sw
                    ),
                ));
            }
            let bound = q.iter().map(|&w| (w as i32).unsigned_abs() as u64).sum::<u64>()
                * Q_MAX as u64
                + (b as i64).unsigned_abs();
            if bound > i32::MAX as u64 {
                return Err(refuse(
                    &self.name,
                    format!("the accumulator of output {o} can reach {bound}, beyond int32"),
                ));
            }
            let m = in_scale * sw / out_scale;
            let r = Requant::choose(m, bound)
                .map_err(|e| requant_error(&format!("{} (output {o})", self.name), e))?;
            requant_neg.push(match act {
                IntActivation::LeakyRelu => {
                    let slope = self.act.parameter().unwrap_or(0.0);
                    Requant {
                        multiplier: (m * slope * (1u64 << r.shift) as f64).round() as i32,
                        shift: r.shift,
                    }
                }
                _ => r,
            });
            weights.extend(q);
            bias.push(b as i32);
            requant.push(r);
            weight_scales.push(sw);
            max_acc.push(bound);
        }
        if act != IntActivation::LeakyRelu {
            requant_neg.clear();
        }
        Ok(QuantDense {
            name: self.name.clone(),
            din,
            dout,
            weights,
            bias,
            requant,
            requant_neg,
            act,
            in_scale,
            weight_scales,
            out_scale,
            max_acc,
        })
    }
}
