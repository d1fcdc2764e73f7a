//! Everything a network is built from, as plain data: the specs of [`SetNetwork`](crate::SetNetwork)
//! and [`MEmbedding`](crate::MEmbedding) and their parts (activations, initialisers, poolings,
//! softmax temperatures), with serde (TOML or JSON, unknown keys rejected), parsing of the
//! `name(arg)` strings, and validation.
//!
//! This module is a leaf: it uses no other part of dme but its error type and the [`Scalar`](crate::Scalar)
//! trait. The arithmetic of each part lives beside the code that runs it ([`crate::layer`] for
//! activations, [`crate::pool`] for poolings); the enums are re-exported there too.
//!
//! ```
//! use dme::spec::{Activation, Init, Pooling, SetNetworkSpec};
//! let spec: SetNetworkSpec = toml::from_str(r#"
//!     [[sets]]
//!     name = "objects"
//!     input_dim = 4
//!     phi = [32]
//!     activation = "leaky_relu(0.2)"
//!     pooling = ["mean", "softmax"]
//!     [head]
//!     widths = [16]
//!     output_dim = 2
//!     output_init = "normc(0.01)"
//! "#).unwrap();
//! spec.validate()?;
//! assert_eq!(spec.sets[0].activation, Activation::LEAKY_RELU);
//! assert_eq!(spec.sets[0].pooling, vec![Pooling::Mean, Pooling::Softmax]);
//! assert_eq!(spec.head.as_ref().unwrap().output_init, Init::NormalizedColumns(0.01));
//! assert_eq!(spec.concat_dim(), 64);
//! # Ok::<(), dme::Error>(())
//! ```

mod activation;
mod call;
mod embedding;
mod init;
mod network;
mod pooling;

pub use activation::Activation;
pub use call::shortest;
pub use embedding::EmbeddingSpec;
pub use init::{BetaInit, Init};
pub use network::{FlatSpec, HeadSpec, SetNetworkSpec};
pub(crate) use pooling::validate_poolings;
pub use pooling::{one_or_many_poolings, Pooling};
