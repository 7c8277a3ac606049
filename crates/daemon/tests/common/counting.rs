//! A counting global allocator for allocation tests: counts allocations (and reallocations)
//! made by threads that switched counting on, records the first 64 sizes and the backtrace of
//! the first one, so a failing test can say what allocated and where.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use std::sync::Mutex;

pub struct Counting;

thread_local! {
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static IN_HOOK: Cell<bool> = const { Cell::new(false) };
}

const KEEP: usize = 64;
static COUNT: AtomicUsize = AtomicUsize::new(0);
static SIZES: [AtomicUsize; KEEP] = [const { AtomicUsize::new(0) }; KEEP];
// Captured unresolved (unwinding only) and resolved in `report()`: resolving symbols inside
// the allocator opens files and disturbs the code under test.
static FIRST_SITE: Mutex<Option<std::backtrace::Backtrace>> = Mutex::new(None);

fn note(size: usize) {
    let active = ACTIVE.try_with(|a| a.get()).unwrap_or(false);
    let in_hook = IN_HOOK.try_with(|h| h.get()).unwrap_or(true);
    if !active || in_hook {
        return;
    }
    let n = COUNT.fetch_add(1, Relaxed);
    if n < KEEP {
        SIZES[n].store(size, Relaxed);
    }
    if n == 0 {
        // Keep the interrupted code's errno intact.
        // SAFETY: __errno_location always returns this thread's valid errno slot.
        let errno = unsafe { *libc::__errno_location() };
        IN_HOOK.with(|h| h.set(true));
        let bt = std::backtrace::Backtrace::force_capture();
        if let Ok(mut site) = FIRST_SITE.lock() {
            *site = Some(bt);
        }
        IN_HOOK.with(|h| h.set(false));
        unsafe { *libc::__errno_location() = errno };
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note(l.size());
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(p, l, new_size) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

/// Count allocations of the calling thread from now on (`true`) or not (`false`).
pub fn set_counting(on: bool) {
    ACTIVE.with(|a| a.set(on));
}

/// Reset the count and the recorded sizes and site.
pub fn reset() {
    COUNT.store(0, Relaxed);
    for s in &SIZES {
        s.store(0, Relaxed);
    }
    if let Ok(mut site) = FIRST_SITE.lock() {
        *site = None;
    }
}

/// Allocations counted since the last reset.
pub fn count() -> usize {
    COUNT.load(Relaxed)
}

/// Sizes of the first (up to 64) counted allocations.
pub fn sizes() -> Vec<usize> {
    SIZES[..count().min(KEEP)]
        .iter()
        .map(|s| s.load(Relaxed))
        .collect()
}

/// A human-readable report: count, sizes, and the backtrace of the first allocation.
pub fn report() -> String {
    let site = FIRST_SITE
        .lock()
        .ok()
        .and_then(|s| s.as_ref().map(|b| b.to_string()))
        .unwrap_or_default();
    format!(
        "{} allocation(s), sizes (first {KEEP}): {:?}\nfirst allocation at:\n{site}",
        count(),
        sizes()
    )
}
