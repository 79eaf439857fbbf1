//! Geometry on real and constructed files: the world affine on segyio's rotated-survey files,
//! step and direction of line numbers, 2D lines and the unstructured fallback.

mod common;

use seisocc::segy::header::TraceHeader;
use seisocc::segy::{infer_geometry, GeometryOptions, ReadOptions, SegyFile, Sorting, SurveyKind};

#[test]
fn rotated_surveys_fit_an_exact_affine() {
    let Some(data) = common::test_data("rotated_surveys_fit_an_exact_affine") else {
        return;
    };
    let mut rotations = Vec::new();
    for name in [
        "normal",
        "acute",
        "right",
        "obtuse",
        "straight",
        "reflex",
        "left",
        "inv-acute",
    ] {
        let path = data.join(format!("segy/segyio/{name}-small.sgy"));
        let file = SegyFile::open(&path, &ReadOptions::default()).unwrap();
        let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
        let a = g.affine.unwrap_or_else(|| panic!("{name}: no affine"));
        assert!(a.max_residual < 1e-6, "{name}: residual {}", a.max_residual);
        // Every trace's header position is where the affine puts its inline/crossline.
        for t in 0..file.traces() {
            let raw = file.trace_bytes(t).unwrap();
            let h = TraceHeader::new(&raw, file.layout.endian);
            let [x, y] = a.world(h.word(189) as f64, h.word(193) as f64);
            assert!(
                (x - h.cdp_x()).abs() < 1e-6 && (y - h.cdp_y()).abs() < 1e-6,
                "{name} trace {t}"
            );
        }
        let corners = g.corners().unwrap();
        assert_eq!(
            (corners[0].0, corners[0].1, corners[3].0, corners[3].1),
            (1, 20, 5, 24),
            "{name}"
        );
        rotations.push(
            a.per_inline[1]
                .atan2(a.per_inline[0])
                .to_degrees()
                .rem_euclid(360.0)
                .round() as i64,
        );
    }
    // The eight files turn the inline direction through the compass in steps of 45°.
    let mut sorted = rotations.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), 8, "distinct rotations: {rotations:?}");
}

/// Rewrites the inline/crossline/CDP words of a synthetic file's traces.
fn patch_headers(bytes: &mut [u8], trace_bytes: usize, f: impl Fn(usize) -> (i32, i32, i32)) {
    let traces = (bytes.len() - 3600) / trace_bytes;
    for t in 0..traces {
        let (il, xl, cdp) = f(t);
        let h = &mut bytes[3600 + t * trace_bytes..];
        h[188..192].copy_from_slice(&il.to_be_bytes());
        h[192..196].copy_from_slice(&xl.to_be_bytes());
        h[20..24].copy_from_slice(&cdp.to_be_bytes());
    }
}

fn synth_bytes(dims: &str) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.sgy");
    let out = common::seisocc()
        .args(["synth", "channel", "--dims", dims, "-o"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success());
    std::fs::read(path).unwrap()
}

#[test]
fn descending_lines_and_steps_keep_file_order() {
    let mut bytes = synth_bytes("4,3,10");
    // Crossline-sorted, inlines 40, 35, 30, 25 (step -5), crosslines 7, 9, 11 (step 2).
    patch_headers(&mut bytes, 280, |t| {
        (40 - 5 * (t % 4) as i32, 7 + 2 * (t / 4) as i32, 0)
    });
    let file = SegyFile::from_bytes("patched", bytes, &ReadOptions::default()).unwrap();
    let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
    assert_eq!(
        (
            g.inlines.first,
            g.inlines.last,
            g.inlines.step,
            g.inlines.count
        ),
        (40, 25, -5, 4)
    );
    assert_eq!(
        (g.crosslines.first, g.crosslines.step, g.crosslines.count),
        (7, 2, 3)
    );
    assert_eq!(g.sorting, Sorting::Crossline);
    assert_eq!(
        g.trace_at(1, 2),
        Some(9),
        "inline 35, crossline 11 is the 10th trace"
    );
}

#[test]
fn constant_line_words_make_a_2d_line_or_unstructured_traces() {
    let mut bytes = synth_bytes("1,12,10");
    patch_headers(&mut bytes, 280, |t| (0, 0, 1000 + 2 * t as i32));
    let file = SegyFile::from_bytes("line", bytes.clone(), &ReadOptions::default()).unwrap();
    let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
    assert_eq!(g.kind, SurveyKind::Line2d);
    assert_eq!(
        (g.crosslines.first, g.crosslines.step, g.crosslines.count),
        (1000, 2, 12)
    );
    patch_headers(&mut bytes, 280, |_| (0, 0, 0));
    let file = SegyFile::from_bytes("nothing", bytes, &ReadOptions::default()).unwrap();
    let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
    assert_eq!(
        (g.kind, g.sorting, g.crosslines.count),
        (SurveyKind::Unstructured, Sorting::Unstructured, 12)
    );
}

#[test]
fn unsorted_files_are_indexed() {
    let mut bytes = synth_bytes("3,3,10");
    let order = [4, 0, 8, 2, 6, 1, 7, 3, 5];
    patch_headers(&mut bytes, 280, |t| {
        (1 + (order[t] / 3) as i32, 1 + (order[t] % 3) as i32, 0)
    });
    let file = SegyFile::from_bytes("shuffled", bytes, &ReadOptions::default()).unwrap();
    let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
    assert_eq!(g.sorting, Sorting::Unsorted);
    assert_eq!(g.missing, 0);
    for (t, &cell) in order.iter().enumerate() {
        assert_eq!(g.trace_at(cell / 3, cell % 3), Some(t as u64));
    }
}

#[test]
fn info_single_pass_geometry_equals_the_header_pass() {
    let Some(data) = common::test_data("info_single_pass_geometry_equals_the_header_pass") else {
        return;
    };
    let mut compared = 0;
    for path in common::files_below(&data.join("segy")) {
        let Ok(file) = SegyFile::open(&path, &ReadOptions::default()) else {
            continue;
        };
        for options in [
            GeometryOptions::default(),
            GeometryOptions {
                duplicates: seisocc::segy::DuplicatePolicy::Last,
                ..Default::default()
            },
        ] {
            let direct = infer_geometry(&file, &options);
            let info = seisocc::segy::report::survey_info(
                &path,
                &seisocc::segy::report::InfoOptions {
                    read: ReadOptions::default(),
                    geometry: options,
                },
                &|_| {},
            );
            match (direct, info) {
                (Ok(g), Ok(r)) => {
                    assert_eq!(
                        (g.inlines, g.crosslines, g.sorting, g.missing, g.kind),
                        (r.inlines, r.crosslines, r.sorting, r.missing_traces, r.kind),
                        "{}",
                        path.display()
                    );
                    compared += 1;
                }
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                (a, b) => panic!(
                    "{}: {:?} vs {:?}",
                    path.display(),
                    a.map(|g| g.traces),
                    b.map(|r| r.traces)
                ),
            }
        }
    }
    assert!(compared > 100, "compared {compared}");
}

/// Regression (found by the fuzzer): two inline numbers 2^31 apart made the axis step wrap in
/// i32 and geometry inference panic. Now the step is i64 and the grid reads.
#[test]
fn line_numbers_far_apart_do_not_overflow_the_step() {
    let bytes =
        std::fs::read(common::repo_root().join("fuzz/regressions/axis-step-overflow.bin")).unwrap();
    let file = SegyFile::from_bytes("axis-step-overflow", bytes, &ReadOptions::default()).unwrap();
    let g = infer_geometry(&file, &GeometryOptions::default()).unwrap();
    assert_eq!(
        (
            g.inlines.first,
            g.inlines.last,
            g.inlines.step,
            g.inlines.count
        ),
        (i32::MIN, 0, 1 << 31, 2)
    );
    assert_eq!((g.trace_at(0, 0), g.trace_at(1, 0)), (Some(0), Some(1)));
}
