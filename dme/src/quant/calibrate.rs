//! Calibration: the network's layers read out of its flat parameters, run in f32 layer by layer
//! on recorded inputs, keeping every tensor's largest magnitude (the activation scales).

use super::refuse;
use crate::error::{Error, Result};
use crate::network::{NetworkInput, SetNetwork};
use crate::pool;
use crate::set::SetBatch;
use crate::spec::{Activation, Pooling};
use ndarray::{concatenate, Array2, ArrayView2, Axis};

/// One f32 dense layer, `[dout, din]` weights.
pub(super) struct FloatDense {
    pub name: String,
    pub din: usize,
    pub dout: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub act: Activation,
}

pub(super) struct FloatSet {
    pub name: String,
    pub din: usize,
    pub layers: Vec<FloatDense>,
    pub poolings: Vec<Pooling>,
    pub d_phi: usize,
    pub col: usize,
}

pub(super) struct FloatFlat {
    pub din: usize,
    pub layers: Vec<FloatDense>,
    pub col: usize,
}

/// A network as a list of plain layers.
pub(super) struct FloatNet {
    pub sets: Vec<FloatSet>,
    pub flat: Option<FloatFlat>,
    pub head: Vec<FloatDense>,
    pub concat_dim: usize,
}

/// The largest magnitude of every tensor the integer network scales.
pub(super) struct Ranges {
    pub set_inputs: Vec<f64>,
    pub set_layers: Vec<Vec<f64>>,
    pub flat_input: f64,
    pub flat_layers: Vec<f64>,
    /// The concatenation, and the last phi layer of every set that writes into it directly.
    pub concat: f64,
    pub head_layers: Vec<f64>,
}

fn dense(
    net: &SetNetwork<f32>,
    prefix: &str,
    din: usize,
    widths: &[usize],
    act: impl Fn(usize) -> Activation,
) -> Result<Vec<FloatDense>> {
    let mut d = din;
    let mut layers = Vec::new();
    for (i, &w) in widths.iter().enumerate() {
        let name = format!("{prefix}.{i}");
        // refused here, before any calibration runs
        super::IntActivation::of(&name, act(i))?;
        let weight = net.param(&format!("{name}.weight"))?.iter().copied().collect();
        let bias = net.param(&format!("{name}.bias"))?.iter().copied().collect();
        layers.push(FloatDense { name, din: d, dout: w, w: weight, b: bias, act: act(i) });
        d = w;
    }
    Ok(layers)
}

fn max_abs(x: ArrayView2<'_, f32>) -> f64 {
    x.iter().fold(0.0f64, |m, &v| m.max((v as f64).abs()))
}

impl FloatDense {
    /// The layer's output in f32. The activation is the networks' own ([`Activation::apply`]);
    /// the product is ndarray's, as the committed exports were calibrated with: the networks'
    /// kernels sum in another order, which moves the output scale in its seventh digit.
    fn forward(&self, x: ArrayView2<'_, f32>) -> Array2<f32> {
        let w = ArrayView2::from_shape((self.dout, self.din), &self.w).expect("layer shape");
        let mut y = x.dot(&w.t());
        y.rows_mut()
            .into_iter()
            .for_each(|mut r| r.iter_mut().zip(&self.b).for_each(|(v, &b)| *v += b));
        y.map_inplace(|v| self.act.apply(std::slice::from_mut(v)));
        y
    }
}

impl FloatNet {
    /// The layers of `net`; a softmax pooling or a mean scale other than 1 is refused here.
    pub fn of(net: &SetNetwork<f32>) -> Result<Self> {
        let spec = net.spec();
        let mut col = 0;
        let mut sets = Vec::new();
        for (k, s) in spec.sets.iter().enumerate() {
            if s.pooling.contains(&Pooling::Softmax) {
                return Err(refuse(
                    &s.name,
                    "its softmax pooling has no integer form (mean, max, min and sum have): export \
                        a network without softmax".into(),
                ));
            }
            if net.mean_scale(k) != Some(1.0) {
                return Err(refuse(
                    &s.name,
                    format!(
                        "its mean pooling is scaled by {:?}; the integer path pools with scale 1",
                        net.mean_scale(k)
                    ),
                ));
            }
            let layers =
                dense(net, &format!("{}.phi", s.name), s.input_dim, &s.phi, |_| s.activation)?;
            let d_phi = s.phi.last().copied().unwrap_or(s.input_dim);
            sets.push(FloatSet {
                name: s.name.clone(),
                din: s.input_dim,
                layers,
                poolings: s.pooling.to_vec(),
                d_phi,
                col,
            });
            col += s.pooling.len() * d_phi;
        }
        let flat = match &spec.flat {
            Some(f) => {
                let layers = dense(net, "flat", f.input_dim, &f.widths, |_| f.activation)?;
                let out = f.widths.last().copied().unwrap_or(f.input_dim);
                let fl = FloatFlat { din: f.input_dim, layers, col };
                col += out;
                Some(fl)
            }
            None => None,
        };
        let head = match &spec.head {
            Some(h) => {
                let mut widths = h.widths.clone();
                widths.push(h.output_dim);
                let n = widths.len();
                dense(net, "head", col, &widths, |i| {
                    if i + 1 == n {
                        h.output_activation
                    } else {
                        h.activation
                    }
                })?
            }
            None => Vec::new(),
        };
        Ok(FloatNet { sets, flat, head, concat_dim: col })
    }

    /// The network's output, layer by layer in f32, every tensor's range folded into `ranges`.
    pub fn record(&self, input: &NetworkInput<f32>, ranges: &mut Ranges) -> Result<Array2<f32>> {
        if input.sets().len() != self.sets.len() || input.flat().is_some() != self.flat.is_some() {
            return Err(Error::Input(format!(
                "calibration input with {} sets and {} flat input, the network has {} and {}",
                input.sets().len(),
                if input.flat().is_some() { "a" } else { "no" },
                self.sets.len(),
                if self.flat.is_some() { "one" } else { "none" }
            )));
        }
        let mut parts: Vec<Array2<f32>> = Vec::new();
        for (k, (s, x)) in self.sets.iter().zip(input.sets()).enumerate() {
            if x.dim() != s.din {
                return Err(Error::Input(format!(
                    "calibration set {:?} has rows of width {}, the network takes {}",
                    s.name,
                    x.dim(),
                    s.din
                )));
            }
            ranges.set_inputs[k] = ranges.set_inputs[k].max(max_abs(x.data()));
            let mut h = x.data().to_owned();
            for (l, d) in s.layers.iter().enumerate() {
                h = d.forward(h.view());
                let m = max_abs(h.view());
                ranges.set_layers[k][l] = ranges.set_layers[k][l].max(m);
                if l + 1 == s.layers.len() && !s.poolings.contains(&Pooling::Sum) {
                    ranges.concat = ranges.concat.max(m);
                }
            }
            if s.layers.is_empty() && !s.poolings.contains(&Pooling::Sum) {
                ranges.concat = ranges.concat.max(max_abs(h.view()));
            }
            let feats = SetBatch::new(h, x.offsets().to_vec())?;
            parts.push(pool::forward(&s.poolings, &feats, None)?);
        }
        if let (Some(f), Some(x)) = (&self.flat, input.flat()) {
            ranges.flat_input = ranges.flat_input.max(max_abs(x));
            let mut h = x.to_owned();
            for (l, d) in f.layers.iter().enumerate() {
                h = d.forward(h.view());
                ranges.flat_layers[l] = ranges.flat_layers[l].max(max_abs(h.view()));
            }
            parts.push(h);
        }
        let views: Vec<ArrayView2<'_, f32>> = parts.iter().map(|p| p.view()).collect();
        let mut h =
            concatenate(Axis(1), &views).map_err(|e| Error::Input(format!("calibration: {e}")))?;
        ranges.concat = ranges.concat.max(max_abs(h.view()));
        for (l, d) in self.head.iter().enumerate() {
            h = d.forward(h.view());
            ranges.head_layers[l] = ranges.head_layers[l].max(max_abs(h.view()));
        }
        Ok(h)
    }
}

impl Ranges {
    pub fn new(net: &FloatNet) -> Self {
        Ranges {
            set_inputs: vec![0.0; net.sets.len()],
            set_layers: net.sets.iter().map(|s| vec![0.0; s.layers.len()]).collect(),
            flat_input: 0.0,
            flat_layers: net.flat.as_ref().map_or(vec![], |f| vec![0.0; f.layers.len()]),
            concat: 0.0,
            head_layers: vec![0.0; net.head.len()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::SetNetworkSpec;
    use ndarray::array;
    use rand::SeedableRng;

    /// The layer-by-layer forward is the network's forward.
    #[test]
    fn the_plain_layers_compute_the_network() {
        let spec: SetNetworkSpec = toml::from_str(
            r#"
            [[sets]]
            name = "agents"
            input_dim = 2
            phi = [8, 6]
            activation = "leaky_relu(0.2)"
            pooling = ["mean", "max", "sum", "min"]
            [[sets]]
            name = "objects"
            input_dim = 3
            phi = []
            pooling = "max"
            [flat]
            input_dim = 2
            widths = [4]
            [head]
            widths = [5]
            activation = "leaky_relu(0.2)"
            output_dim = 3
        "#,
        )
        .unwrap();
        let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(3)).unwrap();
        let agents =
            SetBatch::new(array![[0.1, 0.2], [0.3, -0.4], [0.5, 0.0]], vec![0, 2, 3, 3]).unwrap();
        let objects =
            SetBatch::new(array![[0.1, 0.2, 0.3], [0.3, -0.4, 1.0]], vec![0, 0, 1, 2]).unwrap();
        let x = NetworkInput::new(
            vec![("agents", agents), ("objects", objects)],
            Some(array![[1.0, 0.0], [0.5, 0.5], [-1.0, 2.0]]),
        )
        .unwrap();
        let float = FloatNet::of(&net).unwrap();
        let mut ranges = Ranges::new(&float);
        let got = float.record(&x, &mut ranges).unwrap();
        let want = net.forward(&x).unwrap();
        assert!((&got - &want).iter().all(|e| e.abs() < 1e-5), "{got} vs {want}");
        assert!(
            ranges.concat > 0.0 && ranges.head_layers.iter().all(|&m| m > 0.0),
            "{:?} {:?}",
            ranges.concat,
            ranges.head_layers
        );
    }
}
