//! Fuzzes the specs users type and the server's job requests: mappings, regions, coherence
//! windows, sizes, slice axes, and an occlusion job as JSON (mask, radii, σ, mapping, region,
//! range, kernel), each parsed and, when it parses, used: a mapping evaluated over [0, 1] and at
//! a coarser level, a region resolved against a survey's geometry (it must lie inside), a window
//! checked against a shape. The first byte picks which; the rest is the text. Errors are fine;
//! panics and allocations beyond 64 × the input + 1 MiB are bugs. Mappings that read a file
//! (`lut:`, `opacity:`) are left out: the files are the user's.

#![no_main]

#[path = "common/mod.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use seisocc::occlusion::mapping::Mapping;
use seisocc::occlusion::request::JobRequest;
use seisocc::store::region::RegionSpec;

#[global_allocator]
static ALLOCATOR: common::Counting = common::Counting;

const SHAPE: [usize; 3] = [40, 36, 40];

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    common::bounded(data.len(), 64, 1 << 20, || run(which, text));
});

fn geometry() -> serde_json::Value {
    serde_json::json!({
        "kind": "3d",
        "inlines": {"first": 100, "last": 178, "step": 2, "count": 40},
        "crosslines": {"first": 5, "last": 40, "step": 1, "count": 36},
        "samples": {"count": 40, "interval_us": 4000, "start": 0.0},
    })
}

fn run(which: u8, text: &str) {
    match which % 6 {
        0 => {
            if text.starts_with("lut:") || text.starts_with("opacity:") {
                return;
            }
            if let Ok(m) = text.parse::<Mapping>() {
                let _ = m.describe();
                let m = m.resolved(Some(0.5)).at_level(2);
                for i in 0..=16 {
                    let v = m.visibility(i as f64 / 16.0);
                    assert!(v.is_finite(), "{text}: visibility {v} at {i}/16");
                }
            }
        }
        1 => {
            if let Ok(spec) = text.parse::<RegionSpec>() {
                if let Ok(r) = spec.resolve(&geometry(), SHAPE) {
                    for a in 0..3 {
                        assert!(r.lo[a] <= r.hi[a] && r.hi[a] <= SHAPE[a], "{text}: {r:?}");
                    }
                }
            }
        }
        2 => {
            if let Ok(w) = text.parse::<seisocc::attributes::coherence::Window>() {
                let _ = w.check(SHAPE);
            }
        }
        3 => {
            let _ = seisocc::util::size::parse_size(text);
        }
        4 => {
            if let Ok(request) = serde_json::from_str::<JobRequest>(text) {
                if request.mapping.starts_with("lut:") || request.mapping.starts_with("opacity:") {
                    return;
                }
                if let Ok(job) = request.job() {
                    let _ = job.mask.box_voxels();
                }
            }
        }
        _ => {
            let _ = text.parse::<seisocc::serve::tiles::Axis>();
        }
    }
}
