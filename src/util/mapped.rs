//! Input files read through a memory map, and what happens when reading one fails. A read error
//! (EIO) on a mapped page, or a file truncated under the map, reaches the process as SIGBUS,
//! which would kill it with no word of which file. [`watch`] installs a SIGBUS handler once,
//! and records the file each map holds; the handler writes which input failed and how to read
//! it without the map, and exits with code 1 (an I/O failure). What the command wrote so far is
//! staged, as after a kill: readers refuse it, `--resume` continues it.

use std::path::Path;
use std::sync::atomic::{AtomicPtr, AtomicUsize, Ordering};

/// The message the handler writes (leaked: it must outlive any signal), and its length.
static MESSAGE: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());
static LENGTH: AtomicUsize = AtomicUsize::new(0);

/// Records that `path` is read through a memory map from now on (the last one mapped is named
/// when a mapped read fails), installing the handler on first use.
pub fn watch(path: &Path) {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    let text = format!(
        "seisocc: error: {}: cannot read: an I/O error on the memory-mapped file (SIGBUS: the \
         disk failed, or the file was truncated while being read). SEISOCC_NO_MMAP=1 reads it \
         with positioned reads instead; a store being written is left unfinished, as after a \
         kill (--resume continues it)\n",
        path.display()
    );
    let bytes: &'static mut [u8] = Box::leak(text.into_bytes().into_boxed_slice());
    // The length first, so that a handler never reads past a message; then the message.
    LENGTH.store(0, Ordering::SeqCst);
    MESSAGE.store(bytes.as_mut_ptr(), Ordering::SeqCst);
    LENGTH.store(bytes.len(), Ordering::SeqCst);
    INSTALL.call_once(|| {
        // SAFETY: the handler only calls write(2) and _exit(2), which are async-signal-safe,
        // on a message that is never freed.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_sigbus as *const () as usize;
            action.sa_flags = libc::SA_SIGINFO;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(libc::SIGBUS, &action, std::ptr::null_mut());
        }
    });
}

extern "C" fn on_sigbus(_: libc::c_int, _: *mut libc::siginfo_t, _: *mut libc::c_void) {
    let message = MESSAGE.load(Ordering::SeqCst);
    let len = LENGTH.load(Ordering::SeqCst);
    // SAFETY: `message` points to `len` bytes that are never freed (or is null with len 0).
    unsafe {
        if !message.is_null() && len > 0 {
            libc::write(2, message.cast(), len);
        }
        libc::_exit(1);
    }
}
