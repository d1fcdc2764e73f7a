//! The fast inference path allocates nothing once its workspace is warm (a counting global
//! allocator in this test binary checks it).
//!
//! Only the threads that run dme's work are counted: the test's own thread and rayon's workers.
//! The test harness's main thread allocates while it waits for the test (its timeout queue and
//! channel registration); on a loaded machine that can fall inside a measured window.

use dme::{NetworkInput, SetBatch, SetNetwork, SetNetworkSpec, Workspace};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // const-initialised without a destructor: reading it never allocates
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.with(Cell::get) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn warm_forward_with_allocates_nothing() {
    use rand::SeedableRng;
    // every worker is started (and marked) before anything is measured
    COUNTED.with(|c| c.set(true));
    rayon::broadcast(|_| COUNTED.with(|c| c.set(true)));
    let spec: SetNetworkSpec = toml::from_str(
        r#"
        [[sets]]
        name = "agents"
        input_dim = 5
        phi = [64]
        activation = "leaky_relu"
        pooling = "mean"
        [[sets]]
        name = "objects"
        input_dim = 6
        phi = [64]
        pooling = "softmax"
        [flat]
        input_dim = 4
        widths = [64]
        [head]
        widths = [64]
        output_dim = 4
    "#,
    )
    .unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0)).unwrap();
    // one tile (the per-step policy call of a 10-agent swarm) and many tiles in parallel
    for (batch, free) in [(10usize, false), (1000, true), (1000, false)] {
        let a = SetBatch::from_lengths(
            ndarray::Array2::from_elem((batch * 9, 5), 0.1f32),
            &vec![9; batch],
        )
        .unwrap();
        let o = SetBatch::from_lengths(
            ndarray::Array2::from_elem((batch * 4, 6), 0.2f32),
            &vec![4; batch],
        )
        .unwrap();
        let input = NetworkInput::new(
            vec![("agents", a), ("objects", o)],
            Some(ndarray::Array2::from_elem((batch, 4), 0.3f32)),
        )
        .unwrap();
        let mut ws = if free { Workspace::allocation_free() } else { Workspace::new() };
        let first = net.forward_with(&input, &mut ws).unwrap().to_owned();
        let _ = net.forward_with(&input, &mut ws).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        for _ in 0..20 {
            let y = net.forward_with(&input, &mut ws).unwrap();
            assert_eq!(y[[0, 0]], first[[0, 0]]);
        }
        let after = ALLOCS.load(Ordering::SeqCst);
        if batch <= 10 || free {
            assert_eq!(
                after - before,
                0,
                "batch {batch}: {} allocations in 20 warm calls",
                after - before
            );
        } else {
            // Workspace::new hands products above 256 rows to gemm, which allocates its packing
            // buffers (two per product); dme itself allocates nothing per tile.
            let tiles = batch.div_ceil(dme::TILE_SETS);
            assert!(
                after - before <= 20 * tiles * 6 * 2,
                "batch {batch}: {} allocations in 20 warm calls",
                after - before
            );
        }
    }
}
