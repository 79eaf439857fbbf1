//! Page-aligned byte buffers (what `O_DIRECT` needs) for shards, and the spare ones back from
//! the writer thread, reused for the next shard.

use std::sync::Mutex;

/// A page-aligned byte buffer (what `O_DIRECT` needs), grown in whole pages, never shrunk.
#[derive(Default)]
pub struct AlignedBuffer {
    pages: Vec<Page>,
}

#[derive(Clone, Copy)]
#[repr(C, align(4096))]
struct Page([u8; PAGE]);

pub(crate) const PAGE: usize = 4096;

impl AlignedBuffer {
    /// Makes room for at least `len` bytes (new bytes are zero).
    pub fn reserve(&mut self, len: usize) {
        let pages = len.div_ceil(PAGE);
        if self.pages.len() < pages {
            self.pages.resize(pages, Page([0; PAGE]));
        }
    }

    /// All its bytes (a whole number of pages).
    pub fn bytes(&self) -> &[u8] {
        // SAFETY: pages are plain bytes, contiguous in the Vec.
        unsafe { std::slice::from_raw_parts(self.pages.as_ptr().cast(), self.pages.len() * PAGE) }
    }

    pub fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as in `bytes`, borrowed mutably once.
        unsafe {
            std::slice::from_raw_parts_mut(self.pages.as_mut_ptr().cast(), self.pages.len() * PAGE)
        }
    }
}

/// Buffers back from the writer thread, for the next shard.
static SPARE: Mutex<Vec<AlignedBuffer>> = Mutex::new(Vec::new());

/// A buffer for a shard to be handed to the writer thread: one back from it when there is one.
pub fn spare_buffer() -> AlignedBuffer {
    SPARE
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .pop()
        .unwrap_or_default()
}

pub(crate) fn recycle(buffer: AlignedBuffer) {
    let mut spare = SPARE.lock().unwrap_or_else(|p| p.into_inner());
    // Bounded by the shards ever in flight at once; more would only hold memory.
    if spare.len() < 8 {
        spare.push(buffer);
    }
}
