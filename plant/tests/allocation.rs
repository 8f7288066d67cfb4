//! The production integrator's step allocates nothing, on any of its threads: a global
//! allocator counts every heap allocation of the process.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use plant::dynamics::{Controls, Environment};
use plant::integrate::{MultiRate, MultiRateOptions};
use plant::trim::{trim_level_flight, TrimRequest};
use plant::{sample, Model, ModelOptions};

struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Macro steps with the controls moving (an elevator doublet: the histories are shifted to the
/// new controls) and four elastic sub-steps: no allocation on the main or the elastic thread.
#[test]
fn multirate_steps_allocate_nothing() {
    let model = Model::build(sample::gtm().unwrap(), ModelOptions::with_n(5)).unwrap();
    let t = trim_level_flight(&model, &TrimRequest::default()).unwrap();
    let env = Environment::default();
    let options = MultiRateOptions { elastic_substeps: 4, ..MultiRateOptions::default() };
    let mut m = MultiRate::new(&model, &t.state, &t.controls, &env, options).unwrap();
    let doublet = |k: usize| {
        let offset = match k {
            200..=399 => 0.005,
            400..=599 => -0.005,
            _ => 0.0,
        };
        Controls { elevator_rad: t.controls.elevator_rad + offset, ..t.controls }
    };
    for k in 0..100 {
        m.step(&model, &doublet(k), &env).unwrap();
    }
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for k in 100..1000 {
        m.step(&model, &doublet(k), &env).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(m.propagator_refreshes(), 0, "the doublet stays inside the refresh tolerance");
    assert_eq!(after - before, 0, "{} allocations in 900 steps", after - before);
}
