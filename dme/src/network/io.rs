//! Saving and loading: a network as safetensors (tensors named as in the layout, the spec as
//! JSON in the metadata), so a file loads in PyTorch too.

use super::plan::build_plan;
use super::SetNetwork;
use crate::error::{Error, Result};
use crate::params::read_metadata;
use crate::scalar::Scalar;
use crate::spec::SetNetworkSpec;
use std::collections::HashMap;

impl<F: Scalar> SetNetwork<F> {
    /// The model as safetensors bytes: tensors named as in the layout, the spec as JSON under
    /// the metadata key `dme.spec`, the dtype under `dme.dtype`.
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        self.to_safetensors_with_metadata(HashMap::new())
    }

    /// [`SetNetwork::to_safetensors`] with extra metadata entries (keys starting with `dme.` are
    /// reserved); [`SetNetwork::from_safetensors`] ignores them, [`crate::params::read_metadata`]
    /// reads them back.
    pub fn to_safetensors_with_metadata(&self, extra: HashMap<String, String>) -> Result<Vec<u8>> {
        if let Some(k) = extra.keys().find(|k| k.starts_with("dme.")) {
            return Err(Error::Checkpoint(format!("metadata key {k:?} is reserved for dme")));
        }
        let mut meta = extra;
        meta.insert(
            "dme.spec".to_string(),
            serde_json::to_string(&self.spec).expect("specs serialise"),
        );
        meta.insert("dme.dtype".to_string(), F::NAME.to_string());
        meta.insert("dme.format".to_string(), "1".to_string());
        self.layout.to_safetensors(&self.params, meta)
    }

    /// Rebuilds a network from [`SetNetwork::to_safetensors`] bytes.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self> {
        let meta = read_metadata(bytes)?;
        let spec_json = meta
            .get("dme.spec")
            .ok_or_else(|| Error::Checkpoint("the file has no dme.spec metadata".into()))?;
        let spec: SetNetworkSpec = SetNetworkSpec::from_json(spec_json)?;
        spec.validate_for::<F>()?;
        let (_, layout) = build_plan(&spec);
        let params = layout.from_safetensors(bytes)?;
        Self::from_params(spec, params)
    }

    /// Loads parameters from safetensors bytes into this network; the file's tensors must match
    /// this network's names and shapes exactly.
    pub fn load_params_safetensors(&mut self, bytes: &[u8]) -> Result<()> {
        let params = self.layout.from_safetensors(bytes)?;
        self.set_params(&params)
    }

    /// Writes [`SetNetwork::to_safetensors`] to a file, atomically by the rules of
    /// [`crate::atomic`]: a crash leaves the old file or the new one. A symbolic link is
    /// followed; a device or pipe (`/dev/stdout`) is written in place.
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        let path = path.as_ref();
        let bytes = self.to_safetensors()?;
        crate::atomic::write(path, &bytes)
            .map_err(|source| Error::Io { path: path.display().to_string(), source })
    }

    /// Reads a file written by [`SetNetwork::save`].
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path)
            .map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::from_safetensors(&bytes)
    }
}
