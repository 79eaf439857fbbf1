//! Reusable f64 buffers for the kernels' fields.
//!
//! A tile's fields are tens to hundreds of MB; allocating them afresh for every tile costs a
//! page fault and a page clear per 4 KiB, a large share of a box run, so each thread keeps the
//! buffers it used last and hands them out again. Contents are stale: every user writes each
//! element before reading it, or asks for [`zeroed`].

use std::cell::RefCell;

/// Buffers kept per thread (a kernel holds at most about five at once).
const KEEP: usize = 6;

thread_local! {
    static POOL: RefCell<Vec<Vec<f64>>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of `n` values with unspecified contents.
pub fn take(n: usize) -> Vec<f64> {
    let mut v: Vec<f64> = POOL.with(|p| {
        let mut p = p.borrow_mut();
        // The smallest kept buffer already long enough, else the longest (to grow).
        let best = (0..p.len())
            .filter(|&i| p[i].len() >= n)
            .min_by_key(|&i| p[i].len())
            .or_else(|| (0..p.len()).max_by_key(|&i| p[i].len()));
        best.map(|i| p.swap_remove(i)).unwrap_or_default()
    });
    // Stale values where the buffer held some; zeros (written once) beyond.
    if v.len() >= n {
        v.truncate(n);
    } else {
        v.resize(n, 0.0);
    }
    v
}

/// A buffer of `n` zeros.
pub fn zeroed(n: usize) -> Vec<f64> {
    let mut v = take(n);
    v.fill(0.0);
    v
}

/// Returns a buffer for reuse on this thread.
pub fn give(v: Vec<f64>) {
    if v.capacity() == 0 {
        return;
    }
    POOL.with(|p| {
        let mut p = p.borrow_mut();
        p.push(v);
        if p.len() > KEEP {
            let smallest = (0..p.len())
                .min_by_key(|&i| p[i].capacity())
                .expect("non-empty");
            p.swap_remove(smallest);
        }
    });
}

/// A zeroed output volume whose pages the kernel backs with transparent huge pages where it
/// can: an output is written once, in full, and at 4 KiB per fault its first touch is a sizeable
/// share of a box run; numpy asks for the same on its arrays.
pub fn output_zeros(shape: [usize; 3]) -> ndarray::Array3<f32> {
    let v = vec![0.0f32; shape.iter().product()];
    crate::util::huge_pages::advise(v.as_ptr(), v.len());
    ndarray::Array3::from_shape_vec(shape, v).expect("length is the shape's product")
}

/// [`output_zeros`] filled with `value` (the pages advised before they are first touched).
pub fn output_filled(shape: [usize; 3], value: f32) -> ndarray::Array3<f32> {
    let v = crate::util::huge_pages::filled(shape.iter().product(), value);
    ndarray::Array3::from_shape_vec(shape, v).expect("length is the shape's product")
}
