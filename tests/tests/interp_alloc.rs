//! The interpreter makes no heap allocation per evaluation (counting global
//! allocator: this test binary counts every allocation of every thread).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use tfa_codegen::urdf::Robot;
use tfa_tests::{SymbolicPose, examples_path, rng, uniform};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn tape_eval_allocates_nothing() {
    let robot = Robot::from_file(examples_path("robots/ur10.urdf")).unwrap();
    let sp = SymbolicPose::new(&robot, "tool0", "base_link");
    let mut tape = sp.tape.clone();
    let mut symbols = vec![0.0; sp.graph.symbols().len()];
    let mut out = vec![0.0; tape.n_outputs()];
    let mut r = rng(5);
    let configs: Vec<[f64; 6]> = (0..1000)
        .map(|_| std::array::from_fn(|_| uniform(&mut r, -6.0, 6.0)))
        .collect();
    let mut checksum = 0.0;
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for q in &configs {
        for (s, &v) in sp.joints.iter().zip(q) {
            symbols[s.index()] = v;
        }
        tape.eval(&symbols, &mut out).unwrap();
        checksum += out[0];
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "allocations during 1000 evaluations");
    // The counter works: a fresh allocation is seen.
    let v: Vec<u8> = Vec::with_capacity(16);
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > after);
    drop(v);
}
