//! The hot functions of `gilo_core::small` allocate nothing: a counting global allocator (per
//! thread, so the test harness's other threads do not count) sees zero allocations across 1000
//! calls each of hybrid_apply_into, hybrid_compose_into and sample_hybrid_apply_into.

use gilo_core::small::{self, Lobe1, Lobe2, SmallHybrid};
use gilo_core::synthetic::{Rng, spectral_bench_case};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting allocations and reallocations on the calling thread.
struct Counting;

// SAFETY: every call is forwarded unchanged to `System`; counting touches only a const-initialised
// thread-local `Cell`, which needs no allocation.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn hot_functions_do_not_allocate() {
    let (off, diag, input) = spectral_bench_case(&mut Rng::new(1)).unwrap();
    let op = SmallHybrid::from_parts(&off, &diag).unwrap();
    let mut g = Vec::new();
    small::lobes1_from_mixture(&input, &mut g).unwrap();
    let mut out = vec![Lobe1::default(); op.output_len(g.len())];
    let (n_off, n_diag) = op.compose_lens(&op);
    let (mut coff, mut cdiag) = (vec![Lobe2::default(); n_off], vec![Lobe1::default(); n_diag]);
    let mut rng = Rng::new(2);
    let mut check = 0.0;

    let before = allocations();
    for _ in 0..1000 {
        let n = small::hybrid_apply_into(&op, &g, &mut out).unwrap();
        check += small::inner(&g, &out[..n]);
        let (a, b) = small::hybrid_compose_into(&op, &op, &mut coff, &mut cdiag).unwrap();
        check += coff[a - 1].weight + cdiag[b - 1].weight;
        let n = small::sample_hybrid_apply_into(&op, &g, 4, &mut rng, &mut out).unwrap();
        check += out[..n].iter().map(|l| l.weight).sum::<f64>();
    }
    let during = allocations() - before;
    assert!(check.is_finite());
    assert_eq!(during, 0, "{during} allocations in 1000 calls of each hot function");
    // The counter does see this thread's allocations.
    let probe = std::hint::black_box(vec![0u8; 8]);
    assert!(allocations() > before && probe.len() == 8);
}
