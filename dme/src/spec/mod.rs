//! Everything a network is built from, as plain data: the specs of
//! [`SetNetwork`](crate::SetNetwork)
//! and [`MEmbedding`](crate::MEmbedding) and their parts (activations, initialisers, poolings,
//! softmax temperatures), with serde (TOML or JSON, unknown keys rejected), parsing of the
//! `name(arg)` strings, and validation.

mod activation;
mod call;
mod embedding;
mod init;
mod network;
mod pooling;

pub use activation::Activation;
pub(crate) use call::shortest;
pub use embedding::EmbeddingSpec;
pub use init::{BetaInit, Init};
pub use network::{FlatSpec, HeadSpec, SetNetworkSpec};
pub(crate) use pooling::validate_poolings;
pub use pooling::{Pooling, Poolings};
