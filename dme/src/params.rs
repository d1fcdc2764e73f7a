//! The flat parameter buffer: one `Vec<F>` per network, with named views and safetensors I/O.
//!
//! Order (the layout's entries, in this order; gradients use the same order):
//! 1. for each set input `S`, in spec order: `S.phi.0.weight`, `S.phi.0.bias`, … and then
//!    `S.beta` when its pooling list holds softmax;
//! 2. the flat input's MLP: `flat.0.weight`, `flat.0.bias`, …;
//! 3. the head: `head.0.weight`, `head.0.bias`, …, the output layer last.
//!
//! Weights are `[out, in]` (PyTorch's `nn.Linear` layout), row-major; biases and betas are
//! vectors.
//!
//! ```
//! use dme::{SetNetwork, SetNetworkSpec};
//! use rand::SeedableRng;
//! let spec: SetNetworkSpec = toml::from_str(
//!     r#"
//!     [[sets]]
//!     name = "agents"
//!     input_dim = 3
//!     phi = [8]
//!     pooling = "softmax"
//!     [head]
//!     output_dim = 2
//! "#,
//! )
//! .unwrap();
//! let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(1))?;
//! let names: Vec<&str> = net.layout().entries().iter().map(|e| e.name.as_str()).collect();
//! assert_eq!(
//!     names,
//!     ["agents.phi.0.weight", "agents.phi.0.bias", "agents.beta", "head.0.weight", "head.0.bias"]
//! );
//! assert_eq!(net.param("agents.phi.0.weight")?.shape(), &[8, 3]);
//! # Ok::<(), dme::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::scalar::Scalar;
use ndarray::{ArrayViewD, ArrayViewMutD, IxDyn};
use std::collections::HashMap;

/// One named tensor inside the flat buffer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamEntry {
    /// The tensor's name, e.g. `objects.phi.0.weight`.
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Where it starts in the flat buffer.
    pub offset: usize,
}

impl ParamEntry {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// True when the tensor has no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Its range in the flat buffer.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

/// The names, shapes and offsets of a network's parameters.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ParamLayout {
    entries: Vec<ParamEntry>,
    len: usize,
}

impl ParamLayout {
    /// Appends a tensor and returns its offset.
    pub(crate) fn push(&mut self, name: String, shape: Vec<usize>) -> usize {
        let offset = self.len;
        let e = ParamEntry { name, shape, offset };
        self.len += e.len();
        self.entries.push(e);
        offset
    }
    /// All tensors in buffer order.
    pub fn entries(&self) -> &[ParamEntry] {
        &self.entries
    }
    /// Total number of values.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True when there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The entry of a name.
    pub fn entry(&self, name: &str) -> Result<&ParamEntry> {
        self.entries.iter().find(|e| e.name == name).ok_or_else(|| Error::UnknownParameter {
            name: name.to_string(),
            known: self.entries.iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }
    /// A named view into a flat buffer (parameters, gradients or tangents).
    pub fn view<'a, F: Scalar>(&self, buf: &'a [F], name: &str) -> Result<ArrayViewD<'a, F>> {
        self.check_len(buf.len())?;
        let e = self.entry(name)?;
        Ok(ArrayViewD::from_shape(IxDyn(&e.shape), &buf[e.range()]).expect("layout matches"))
    }
    /// A mutable named view into a flat buffer.
    pub fn view_mut<'a, F: Scalar>(
        &self,
        buf: &'a mut [F],
        name: &str,
    ) -> Result<ArrayViewMutD<'a, F>> {
        self.check_len(buf.len())?;
        let e = self.entry(name)?;
        Ok(ArrayViewMutD::from_shape(IxDyn(&e.shape), &mut buf[e.range()]).expect("layout matches"))
    }
    pub(crate) fn check_len(&self, found: usize) -> Result<()> {
        if found != self.len {
            return Err(Error::Shape {
                what: "flat parameter buffer".into(),
                expected: vec![self.len],
                found: vec![found],
            });
        }
        Ok(())
    }

    /// Serialises a buffer in this layout as safetensors bytes with the given metadata.
    pub fn to_safetensors<F: Scalar>(
        &self,
        buf: &[F],
        metadata: HashMap<String, String>,
    ) -> Result<Vec<u8>> {
        self.check_len(buf.len())?;
        let tensors: Vec<(String, RawTensor)> = self
            .entries
            .iter()
            .map(|e| (e.name.clone(), RawTensor::from_scalars(e.shape.clone(), &buf[e.range()])))
            .collect();
        safetensors::serialize(tensors, Some(metadata))
            .map_err(|e| Error::Checkpoint(e.to_string()))
    }

    /// Reads a buffer in this layout from safetensors bytes: every tensor of the layout must be
    /// present with its shape and dtype `F`, no other tensor may be present, every value must
    /// be finite.
    pub fn from_safetensors<F: Scalar>(&self, bytes: &[u8]) -> Result<Vec<F>> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| Error::Checkpoint(e.to_string()))?;
        let mut extra: Vec<&str> =
            st.names().into_iter().filter(|n| self.entry(n).is_err()).collect();
        if !extra.is_empty() {
            extra.sort_unstable();
            return Err(Error::Checkpoint(format!(
                "the file has tensors the network does not: {}",
                extra.join(", ")
            )));
        }
        // every tensor's shape and type first: then the values fill exactly what the file holds,
        // and the one allocation below is no larger than the file
        let mut tensors = Vec::with_capacity(self.entries.len());
        for e in &self.entries {
            let t = st.tensor(&e.name).map_err(|_| {
                Error::Checkpoint(format!("tensor {} is missing from the file", e.name))
            })?;
            if t.shape() != e.shape.as_slice() {
                return Err(Error::Checkpoint(format!(
                    "tensor {} has shape {:?} in the file, the network needs {:?}",
                    e.name,
                    t.shape(),
                    e.shape
                )));
            }
            if t.dtype() != F::DTYPE {
                return Err(Error::Checkpoint(format!(
                    "tensor {} is {:?} in the file, the network is {}",
                    e.name,
                    t.dtype(),
                    F::NAME
                )));
            }
            tensors.push(t);
        }
        let mut out = vec![F::zero(); self.len];
        for (e, t) in self.entries.iter().zip(&tensors) {
            let vals = F::read_le_bytes(t.data());
            crate::error::check_finite(&e.name, &vals)?;
            out[e.range()].copy_from_slice(&vals);
        }
        Ok(out)
    }
}

/// Reads the metadata of safetensors bytes (all of it, dme's `dme.*` keys included).
pub fn read_metadata(bytes: &[u8]) -> Result<HashMap<String, String>> {
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| Error::Checkpoint(e.to_string()))?;
    Ok(meta.metadata().clone().unwrap_or_default())
}

/// One tensor's dtype, shape and little-endian bytes: what `safetensors::serialize` takes. Use it
/// to write companion files (inputs, outputs, offsets) next to a model.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTensor {
    /// The element type.
    pub dtype: safetensors::Dtype,
    /// The shape.
    pub shape: Vec<usize>,
    /// The values, little-endian, row-major.
    pub bytes: Vec<u8>,
}

impl RawTensor {
    /// A tensor of dme scalars.
    pub fn from_scalars<F: Scalar>(shape: Vec<usize>, values: &[F]) -> Self {
        let mut bytes = Vec::new();
        F::write_le_bytes(values, &mut bytes);
        RawTensor { dtype: F::DTYPE, shape, bytes }
    }
    /// A 1-d `i64` tensor (offsets, lengths, indices).
    pub fn from_indices(values: &[usize]) -> Self {
        RawTensor {
            dtype: safetensors::Dtype::I64,
            shape: vec![values.len()],
            bytes: values.iter().flat_map(|&v| (v as i64).to_le_bytes()).collect(),
        }
    }
}

impl safetensors::View for RawTensor {
    fn dtype(&self) -> safetensors::Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        std::borrow::Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}
