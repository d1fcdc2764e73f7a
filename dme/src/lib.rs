//! # dme: deep M-embeddings
//!
//! Permutation-invariant networks on sets, after Gebhardt, Hüttenrauch and Neumann, "Using
//! M-Embeddings to Learn Control Strategies for Robot Swarms" (Swarm Intelligence, 2020;
//! Section 3, the equations cited below are that paper's): every element of a set goes through the
//! same feature network phi, and a pooling — mean (eq. 7), max (eq. 8) or softmax with a learnable
//! temperature per feature (eq. 9), plus sum, min and concatenations of them — turns the set into
//! one vector, whatever the number or order of its elements. A [`SetNetwork`] (Fig. 4) combines
//! several such embeddings with a flat input and a head MLP.
//!
//! Every layer and every network has hand-written, exactly tested derivatives in both modes:
//! reverse ([`SetNetwork::vjp`]) and forward ([`SetNetwork::jvp`]), with all parameters in one
//! flat buffer ([`params`]), so second-order methods such as TRPO's Fisher-vector products
//! are `J^T M J v`.
//!
//! ```
//! use dme::{
//!     EmbeddingSpec, HeadSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec,
//! };
//! use ndarray::array;
//! use rand::SeedableRng;
//!
//! let spec = SetNetworkSpec {
//!     sets: vec![EmbeddingSpec::new("points", 2, vec![32], vec![Pooling::Softmax])],
//!     flat: None,
//!     head: Some(HeadSpec::new(vec![32], 1)),
//! };
//! let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
//! let x = SetBatch::new(array![[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]], vec![0, 2, 3])?;
//! let y = net.forward(&NetworkInput::new(vec![("points", x)], None)?)?;
//! assert_eq!(y.dim(), (2, 1));
//! # Ok::<(), dme::Error>(())
//! ```

#![warn(missing_docs)]

// the crate README's example runs as a doc test
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctest;

// Every type is defined in one module and re-exported here, its one public path; the public
// modules hold functions and the types only they use (the poolings' and layers' arithmetic,
// losses, the optimiser, the parameter buffer, the size limits, atomic file writes).
pub mod atomic;
mod embedding;
mod error;
pub mod fit;
mod kernel;
pub mod layer;
pub mod limits;
pub mod loss;
mod network;
pub mod optim;
pub mod params;
pub mod pool;
pub mod quant;
mod scalar;
mod set;
pub mod shares;
mod spec;
mod sum;
#[cfg(feature = "testing")]
pub mod testing;

pub use embedding::MEmbedding;
pub use error::{Error, Result, SetError};
pub use kernel::instruction_set;
pub use network::{
    Gradients, InputArrays, NetworkInput, SetNetwork, Tape, Workspace, TILE_ROWS, TILE_SETS,
};
pub use scalar::Scalar;
pub use set::{SetBatch, SetBatchBuilder};
pub use spec::{
    Activation, BetaInit, EmbeddingSpec, FlatSpec, HeadSpec, Init, Pooling, Poolings,
    SetNetworkSpec,
};
