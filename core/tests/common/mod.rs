//! The counting allocator the no-allocation tests share. Each test binary
//! installs it with `#[global_allocator] static A: common::Counting = common::Counting;`
//! and reads [`allocs`]: allocations on this thread since it started (per
//! thread, so tests running in parallel do not count).
#![allow(unsafe_code, dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fs;
use std::path::PathBuf;

/// Counts `alloc` and `realloc` calls of the current thread.
pub struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.realloc(p, l, n)
    }
}

/// Allocations on this thread so far.
pub fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

/// The shared test vectors (`testdata/vectors`): (name, design JSON, inputs per channel),
/// in the order of their `INDEX`.
pub fn vectors() -> Vec<(String, String, Vec<Vec<f64>>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../testdata/vectors");
    let index = fs::read_to_string(dir.join("INDEX")).unwrap();
    index
        .lines()
        .filter(|l| !l.is_empty())
        .map(|name| {
            let design = fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
            let csv = fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap();
            let mut rows = csv.lines().filter(|l| !l.starts_with('#'));
            let ni = rows.next().unwrap().split(',').count() - 1;
            let mut inputs = vec![Vec::new(); ni];
            for line in rows {
                for (i, v) in line.split(',').take(ni).enumerate() {
                    inputs[i].push(v.parse::<f64>().unwrap());
                }
            }
            (name.to_string(), design, inputs)
        })
        .collect()
}

mod rng;
#[allow(unused_imports)]
pub use rng::Rng;
