//! The integer forward pass: int8 inputs, each set's rows streamed through phi one at a time
//! into the pooling accumulators, the concatenation and the head; no floating point.

use super::{mean_of, quantize, QuantDense, QuantizedNetwork, MAX_ROWS, Q_MAX};
use crate::error::{Error, Result};
use crate::network::NetworkInput;
use crate::spec::Pooling;
use ndarray::{Array2, ArrayView2};

/// The int8 rows of one set input for a batch: set `s` holds rows `offsets[s]..offsets[s + 1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct IntSets {
    /// The stacked rows, `[rows, width]`.
    pub rows: Array2<i8>,
    /// `n_sets + 1` offsets into `rows`.
    pub offsets: Vec<usize>,
}

/// A batch of int8 inputs, in the network's order of set inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct IntInput {
    /// The set inputs.
    pub sets: Vec<IntSets>,
    /// The flat input, `[batch, width]`.
    pub flat: Option<Array2<i8>>,
}

/// The running state of one set's poolings.
struct Pools {
    sums: Vec<i32>,
    maxs: Vec<i8>,
    mins: Vec<i8>,
}

impl QuantizedNetwork {
    /// Quantises real inputs at the network's input scales (rounded, saturated to ±127).
    pub fn quantize_input(&self, input: &NetworkInput<f32>) -> Result<IntInput> {
        self.check_parts(input.sets().len(), input.flat().is_some())?;
        let sets = self
            .sets
            .iter()
            .zip(input.sets())
            .map(|(s, x)| {
                if x.dim() != s.din {
                    return Err(Error::Input(format!(
                        "set input {:?} has rows of width {}, the network takes {}",
                        s.name,
                        x.dim(),
                        s.din
                    )));
                }
                Ok(IntSets {
                    rows: x.data().mapv(|v| quantize(v, s.in_scale)),
                    offsets: x.offsets().to_vec(),
                })
            })
            .collect::<Result<_>>()?;
        let flat = match (&self.flat, input.flat()) {
            (Some(f), Some(x)) => Some(x.mapv(|v| quantize(v, f.in_scale))),
            _ => None,
        };
        Ok(IntInput { sets, flat })
    }

    /// The int8 output of every sample (the real output is [`QuantizedNetwork::output_scale`]
    /// times it). Errors: inputs that do not fit the network (count, widths, offsets, batch
    /// sizes), or a set of more than [`MAX_ROWS`] rows.
    pub fn forward(&self, input: &IntInput) -> Result<Array2<i8>> {
        let batch = self.check(input)?;
        let mut out = Array2::zeros((batch, self.output_dim));
        let mut sample_sets: Vec<ArrayView2<'_, i8>> = Vec::with_capacity(self.sets.len());
        for b in 0..batch {
            sample_sets.clear();
            for x in &input.sets {
                sample_sets.push(x.rows.slice(ndarray::s![x.offsets[b]..x.offsets[b + 1], ..]));
            }
            let flat = input.flat.as_ref().map(|f| f.row(b).to_vec());
            let y = self.act(&sample_sets, flat.as_deref());
            out.row_mut(b).iter_mut().zip(y).for_each(|(o, v)| *o = v);
        }
        Ok(out)
    }

    /// The number of set inputs and the presence of a flat input against the network's.
    fn check_parts(&self, sets: usize, flat: bool) -> Result<()> {
        if sets != self.sets.len() || flat != self.flat.is_some() {
            return Err(Error::Input(format!(
                "the integer network takes {} set inputs and {} flat input; the input has {sets} \
                    and {}",
                self.sets.len(),
                if self.flat.is_some() { "a" } else { "no" },
                if flat { "one" } else { "none" }
            )));
        }
        Ok(())
    }

    fn check(&self, input: &IntInput) -> Result<usize> {
        self.check_parts(input.sets.len(), input.flat.is_some())?;
        let mut batch = input.flat.as_ref().map(|f| f.nrows());
        for (s, x) in self.sets.iter().zip(&input.sets) {
            let n = x.offsets.len().checked_sub(1).ok_or_else(|| {
                Error::Input(format!("set input {:?}: offsets are empty", s.name))
            })?;
            let ordered = x.offsets.first() == Some(&0)
                && x.offsets.windows(2).all(|w| w[0] <= w[1])
                && x.offsets[n] == x.rows.nrows();
            if !ordered || x.rows.ncols() != s.din {
                return Err(Error::Input(format!(
                    "set input {:?}: {} rows of width {} with offsets that must start at 0, never \
                        decrease and end at the row count (width {} expected)",
                    s.name,
                    x.rows.nrows(),
                    x.rows.ncols(),
                    s.din
                )));
            }
            if let Some(w) = x.offsets.windows(2).position(|w| w[1] - w[0] > MAX_ROWS) {
                return Err(Error::Input(format!(
                    "set {w} of input {:?} has {} rows, beyond the {MAX_ROWS} of the integer path",
                    s.name,
                    x.offsets[w + 1] - x.offsets[w]
                )));
            }
            match batch {
                Some(b) if b != n => {
                    return Err(Error::Input(format!(
                        "set input {:?} holds {n} sets, the batch has {b} samples",
                        s.name
                    )))
                }
                _ => batch = Some(n),
            }
        }
        if let (Some(f), Some(x)) = (&self.flat, &input.flat) {
            if x.ncols() != f.din {
                return Err(Error::Input(format!(
                    "the flat input has {} columns, the network takes {}",
                    x.ncols(),
                    f.din
                )));
            }
        }
        Ok(batch.unwrap_or(0))
    }

    /// One sample's int8 output from its sets' rows and its flat input (checked by the caller):
    /// what the exported C function `act` computes.
    fn act(&self, sets: &[ArrayView2<'_, i8>], flat: Option<&[i8]>) -> Vec<i8> {
        let mut concat = vec![0i8; self.concat_dim];
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (s, rows) in self.sets.iter().zip(sets) {
            let d = s.d_phi;
            let mut pools = Pools {
                sums: vec![0; d],
                maxs: vec![-(Q_MAX as i8); d],
                mins: vec![Q_MAX as i8; d],
            };
            for row in rows.rows() {
                a.clear();
                a.extend(row.iter().copied());
                let h = run_layers(&s.layers, &mut a, &mut b);
                for (j, &v) in h.iter().enumerate() {
                    pools.sums[j] += v as i32;
                    pools.maxs[j] = pools.maxs[j].max(v);
                    pools.mins[j] = pools.mins[j].min(v);
                }
            }
            let n = rows.nrows();
            for (k, (&p, rq)) in s.poolings.iter().zip(&s.pool_requant).enumerate() {
                let out = &mut concat[s.col + k * d..s.col + (k + 1) * d];
                for (j, o) in out.iter_mut().enumerate() {
                    let v: i32 = match p {
                        _ if n == 0 => 0,
                        Pooling::Mean => mean_of(pools.sums[j], n) as i32,
                        Pooling::Max => pools.maxs[j] as i32,
                        Pooling::Min => pools.mins[j] as i32,
                        Pooling::Sum => pools.sums[j],
                        Pooling::Softmax => unreachable!("refused by quantize"),
                    };
                    *o = match rq {
                        Some(r) => r.apply(v),
                        None => v as i8,
                    };
                }
            }
        }
        if let (Some(f), Some(x)) = (&self.flat, flat) {
            a.clear();
            a.extend_from_slice(x);
            let h = run_layers(&f.layers, &mut a, &mut b);
            concat[f.col..f.col + h.len()].copy_from_slice(h);
        }
        a.clear();
        a.extend_from_slice(&concat);
        run_layers(&self.head, &mut a, &mut b).to_vec()
    }
}

/// `x` through `layers` in two ping-pong buffers; returns the buffer with the result.
fn run_layers<'a>(layers: &[QuantDense], a: &'a mut Vec<i8>, b: &'a mut Vec<i8>) -> &'a [i8] {
    let (mut x, mut y) = (a, b);
    for l in layers {
        y.clear();
        y.resize(l.dout, 0);
        l.forward(x, y);
        std::mem::swap(&mut x, &mut y);
    }
    x
}
