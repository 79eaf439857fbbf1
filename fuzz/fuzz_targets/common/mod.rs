//! What the fuzz targets share: a counting allocator that fails an input whose peak of live heap
//! bytes goes over its allowance (nothing may allocate more than its input implies), one rayon
//! thread, and a small real store (ingested from a synthetic survey, with an occlusion volume)
//! that the store targets corrupt one file of at a time, restoring it after each input.

#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

pub struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grew(by: usize) {
    let now = LIVE.fetch_add(by, Relaxed) + by;
    PEAK.fetch_max(now, Relaxed);
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) };
        LIVE.fetch_sub(layout.size(), Relaxed);
    }
    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, layout, new_size) };
        if !q.is_null() {
            if new_size >= layout.size() {
                grew(new_size - layout.size());
            } else {
                LIVE.fetch_sub(layout.size() - new_size, Relaxed);
            }
        }
        q
    }
}

/// Runs `f` on one rayon thread and fails if the peak of live heap bytes it adds goes over
/// `per_byte` × `len` + `slack`. `SEISOCC_FUZZ_ALLOC_STATS=1` prints the peak of every input.
pub fn bounded(len: usize, per_byte: usize, slack: usize, f: impl FnOnce()) {
    static POOL: std::sync::Once = std::sync::Once::new();
    POOL.call_once(|| {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build_global();
    });
    let base = LIVE.load(Relaxed);
    PEAK.store(base, Relaxed);
    f();
    let used = PEAK.load(Relaxed).saturating_sub(base);
    let allowed = per_byte * len + slack;
    static STATS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    if *STATS.get_or_init(|| std::env::var_os("SEISOCC_FUZZ_ALLOC_STATS").is_some()) {
        eprintln!("alloc: input {len} bytes, peak {used} heap bytes");
    }
    assert!(
        used <= allowed,
        "a {len}-byte input made the program hold {used} heap bytes at once (allowed {allowed})"
    );
}

/// A folder of this process's own under the machine's RAM disk (or the temporary folder).
pub fn scratch(name: &str) -> PathBuf {
    let base = if Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let dir = base.join(format!("seisocc-fuzz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir
}

/// A real store, made once per process: a 40 × 36 × 40 channel survey ingested with 16³ bricks
/// (3 × 3 columns, three levels), with an occlusion volume of radius 2.
pub fn template() -> &'static Path {
    static STORE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    STORE.get_or_init(|| {
        use seisocc::synth::{write_survey, SynthKind, SynthSpec};
        let dir = scratch("template");
        let segy = dir.join("c.sgy");
        let spec = SynthSpec {
            kind: SynthKind::Channel,
            dims: [40, 36, 40],
            seed: 1,
            format: seisocc::segy::SampleFormat::Ieee32,
            endian: seisocc::segy::Endian::Big,
        };
        write_survey(&segy, &spec, &|_| {}).expect("the survey");
        let store = dir.join("c.zarr");
        let options = seisocc::ingest::IngestOptions {
            brick: 16,
            ..Default::default()
        };
        seisocc::ingest::ingest(&segy, &store, &options, &|_| {}).expect("the ingest");
        let request = seisocc::occlusion::request::JobRequest {
            radius: Some(2),
            ..Default::default()
        };
        let job = request.job().expect("a job");
        seisocc::occlusion::volume::run(&store, &job, &|_| {}).expect("the occlusion");
        store
    })
}

/// Every file of the template store below `under` whose path ends with `suffix`, sorted.
pub fn template_files(under: &str, suffix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![template().join(under)];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(suffix) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Writes `bytes` over `path` for the duration of `f`, then puts the original back.
pub fn with_file(path: &Path, bytes: &[u8], f: impl FnOnce()) {
    let original = std::fs::read(path).expect("a template file");
    std::fs::write(path, bytes).expect("write the fuzzed file");
    f();
    std::fs::write(path, original).expect("restore the template file");
}

/// The store's readers, run for what they find (errors are fine, panics are not): the report
/// behind `info`, the recorded ranges, bricks of every level of both volumes, the statistics.
pub fn read_everything(store: &Path) {
    let _ = seisocc::store::report::store_report(store);
    let Ok(s) = bricks::Store::open_any(store) else {
        return;
    };
    let _ = s.state();
    let _ = seisocc::store::ranges::stored_range(&s, "amplitude");
    let _ = seisocc::store::ranges::stored_range(&s, "occlusion");
    for name in ["amplitude", "occlusion"] {
        let Ok(v) = s.volume(name) else {
            continue;
        };
        // Level 0's first column, and the first brick of every coarser level (each read
        // decodes its shard's index: the corrupted file is met wherever it is).
        for (k, grid) in v.levels().to_vec().into_iter().enumerate() {
            let depth = if k == 0 { grid.bricks()[2] } else { 1 };
            for kz in 0..depth.min(4) {
                let _ = v.is_stored(k, [0, 0, kz]);
                let _ = v.read_brick(k, [0, 0, kz]);
            }
            let n = grid.shape.map(|n| n.min(grid.brick));
            let _ = v.read_region(k, [0, 0, 0], n);
        }
        let _ = s.read_plain::<f64>(&format!("/{name}/brick_stats/0"));
    }
}
