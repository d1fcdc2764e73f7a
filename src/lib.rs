//! Umbrella package of the workspace: it owns the top-level `examples/`, `benches/` and
//! `tests/`. This library holds only what several of them share.

pub mod bench_shapes;
