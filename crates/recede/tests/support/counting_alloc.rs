//! A counting global allocator for the allocation-free tests, shared by the
//! test binaries (`#[path]`-included; each binary declares the
//! `#[global_allocator]` itself, as only a binary can).
//!
//! [`this_thread`] counts the allocations of the calling thread only: the
//! test harness's own thread may allocate while a test runs (seen under
//! load, 4 allocations that were not the code under test). The code under
//! test runs on the test's thread (sequential paths).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Forwards to the system allocator and counts `alloc` and `realloc` calls.
pub struct Counting;

thread_local! {
    static MINE: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // try_with: the thread-local may already be gone while a thread exits.
    let _ = MINE.try_with(|c| c.set(c.get() + 1));
}

/// Allocations so far by the calling thread.
pub fn this_thread() -> usize {
    MINE.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
