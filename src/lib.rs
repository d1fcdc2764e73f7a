//! Umbrella package of the workspace: it owns the top-level `examples/`, `benches/` and
//! `tests/`. This library holds only what several of them share. The README's code examples
//! are compiled and run as this crate's doc tests.
#![doc = include_str!("../README.md")]

pub mod bench_shapes;
pub mod c_harness;
pub mod fixtures;

// The documentation pages' code stays compiled: their Rust blocks run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../docs/architecture.md")]
struct ArchitectureDoc;
#[cfg(doctest)]
#[doc = include_str!("../docs/performance.md")]
struct PerformanceDoc;
#[cfg(doctest)]
#[doc = include_str!("../docs/results.md")]
struct ResultsDoc;
#[cfg(doctest)]
#[doc = include_str!("../docs/guide.md")]
struct GuideDoc;
