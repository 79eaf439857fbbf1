//! Memory the kernel backs with transparent huge pages where it can (`MADV_HUGEPAGE`, a hint
//! where the system's THP setting is `madvise`): for large buffers written in full whose 4 KiB
//! first-touch faults, or whose TLB misses under strided access, would cost. Used by the
//! occlusion outputs and by ingest's column buffers (into which the decode writes each trace
//! across every brick of the column, a megabyte apart).

/// `n` values `value` in memory advised for huge pages before it is first touched.
pub fn filled(n: usize, value: f32) -> Vec<f32> {
    let mut v = Vec::with_capacity(n);
    advise(v.as_ptr(), n);
    v.resize(n, value);
    v
}

/// Asks for huge pages over the 2 MiB-aligned part of `len` f32 at `ptr`, memory this
/// process allocated (a hint: errors are ignored).
pub fn advise(ptr: *const f32, len: usize) {
    #[cfg(not(target_os = "linux"))]
    let _ = (ptr, len);
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = (ptr as usize).next_multiple_of(HUGE);
        let end = (ptr as usize + len * std::mem::size_of::<f32>()) & !(HUGE - 1);
        if end > start {
            // SAFETY: the range lies inside the allocation; MADV_HUGEPAGE changes neither
            // its contents nor its mapping, only how later faults are served.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
}
