//! Allocation counting through the C API: `mptrack_controller_new` allocates,
//! `mptrack_controller_step` allocates nothing (as `FeedbackFeedforward::step` does not:
//! crates/mptrack-sim/tests/alloc.rs), also when it fails on a NULL pointer.
//!
//! A counting global allocator wraps [`System`]; counting is armed per thread, only around
//! the calls measured, so the harness's threads never enter the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ptr;

use mptrack_c::{
    MPTRACK_ERR_NULL, MPTRACK_OK, MptrackController, MptrackError, MptrackReferenceRow,
    MptrackStepOutput, mptrack_controller_free, mptrack_controller_new, mptrack_controller_step,
};

struct Counting;

thread_local! {
    /// Whether this thread's allocations are counted.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    /// This thread's count while armed.
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the thread-locals may already be gone while a thread shuts down.
    if ARMED.try_with(Cell::get).unwrap_or(false) {
        COUNT.with(|c| c.set(c.get() + 1));
    }
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; `note`
// touches only const-initialised thread-locals and allocates nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f` with counting armed on this thread; returns the allocations it made.
fn allocations<R>(f: impl FnOnce() -> R) -> (usize, R) {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let r = std::hint::black_box(f());
    ARMED.with(|a| a.set(false));
    (COUNT.with(Cell::get), r)
}

#[test]
fn the_step_allocates_nothing() {
    // A straight reference at 10 m/s for 20 s.
    let rows: Vec<MptrackReferenceRow> = (0..=200)
        .map(|k| {
            let t = 0.1 * k as f64;
            MptrackReferenceRow {
                t,
                s: 10.0 * t,
                v: 10.0,
                ..Default::default()
            }
        })
        .collect();
    let mut ctl: *mut MptrackController = ptr::null_mut();
    let (n_new, code) = allocations(|| {
        // SAFETY: `rows` is valid for its length; `ctl` is writable; no TOML (defaults).
        unsafe {
            mptrack_controller_new(
                ptr::null(),
                0,
                rows.as_ptr(),
                rows.len(),
                ptr::null(),
                0,
                &mut ctl,
                ptr::null_mut(),
            )
        }
    });
    assert_eq!(code, MPTRACK_OK);
    assert!(n_new > 0, "setup allocates");
    let mut out = std::mem::MaybeUninit::<MptrackStepOutput>::uninit();
    // 3 s of steps: 150 feedback steps, 30 trajectory optimizations.
    let (n_step, ok) = allocations(|| {
        (0..150).all(|k| {
            let t = 0.02 * k as f64;
            let x = [10.0 * t, 0.05, 0.0, 0.0, 10.0, 0.0];
            // SAFETY: `ctl` is live, `x` holds 6 doubles, `out` is writable.
            let code = unsafe {
                mptrack_controller_step(ctl, t, x.as_ptr(), out.as_mut_ptr(), ptr::null_mut())
            };
            code == MPTRACK_OK
        })
    });
    assert!(ok);
    assert_eq!(n_step, 0, "the step allocated {n_step} times");
    // A failure writes its message into the caller's error without allocating either.
    let mut err = std::mem::MaybeUninit::<MptrackError>::uninit();
    let (n_null, code) = allocations(|| {
        // SAFETY: the NULL state is what is tested; the other pointers are valid.
        unsafe {
            mptrack_controller_step(ctl, 3.0, ptr::null(), out.as_mut_ptr(), err.as_mut_ptr())
        }
    });
    assert_eq!((code, n_null), (MPTRACK_ERR_NULL, 0));
    // SAFETY: `ctl` is live and freed once.
    unsafe { mptrack_controller_free(ctl) };
}
