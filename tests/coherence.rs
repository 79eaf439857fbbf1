//! `seisocc attribute coherence|semblance`: C2 and C3, plain and dip-steered, on a real survey
//! (segyio's cropped F3, with missing traces and a muted zone cut into it) against an independent
//! numpy oracle; the layers scene's fault as a low-coherence plane; coherence as the input of
//! occlusion and as the second axis of a render's TF; bad requests refused.

mod common;

use std::path::Path;

use common::{os, seisocc, seisocc_ok};

use bricks::Store;

fn write_f32(path: &Path, v: &[f32]) {
    std::fs::write(
        path,
        v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
    .unwrap();
}

fn read_volume(store: &Store, name: &str) -> (Vec<f32>, [usize; 3]) {
    let v = store.volume(name).unwrap();
    assert_eq!(v.attributes()["state"], "complete", "{name}");
    assert!(v.levels().len() > 1, "{name}: LODs");
    let shape = v.levels()[0].shape;
    let data = v.read_region(0, [0; 3], shape).unwrap();
    (data.into_raw_vec_and_offset().0, shape)
}

#[test]
fn coherence_of_f3_equals_the_numpy_oracle() {
    let test = "coherence_of_f3_equals_the_numpy_oracle";
    let Some(data) = common::test_data(test) else {
        return;
    };
    let Some(python) = common::oracle_python(test, "numpy") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let f3 = dir.path().join("f3.zarr");
    common::f3_store(&data, &f3);
    let (mut x, shape) = {
        let store = Store::open_any(&f3).unwrap();
        let v = store.volume("amplitude").unwrap();
        let shape = v.levels()[0].shape;
        (
            v.read_region(0, [0; 3], shape)
                .unwrap()
                .into_raw_vec_and_offset()
                .0,
            shape,
        )
    };
    let [ni, nj, ns] = shape;
    // Missing traces (one at a corner, one inside, one on a brick boundary, so that a halo
    // holds it), a trace with a single bad sample, and a muted zone (zeros) over a block of
    // traces: the edge cases, in a real survey.
    let at = |i: usize, j: usize, t: usize| (i * nj + j) * ns + t;
    for (i, j) in [(0, 0), (5, 7), (15, 9), (16, 3)] {
        x[at(i, j, 0)..at(i, j, 0) + ns].fill(f32::NAN);
    }
    x[at(9, 12, 40)] = f32::INFINITY;
    for i in 2..8 {
        for j in 10..16 {
            x[at(i, j, 0)..at(i, j, 0) + 20].fill(0.0);
        }
    }
    let raw = dir.path().join("amp.f32");
    write_f32(&raw, &x);
    let zarr = dir.path().join("cut.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os(&format!("{ni},{nj},{ns}")),
        os("--brick"),
        os("16"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    let window = "1,2,4";
    for (m, dip) in [
        ("semblance", false),
        ("coherence", false),
        ("semblance", true),
        ("coherence", true),
    ] {
        let name = if dip {
            format!("{m}_dip")
        } else {
            m.to_string()
        };
        let mut args = vec![
            os("attribute"),
            zarr.as_os_str(),
            os(m),
            os("--window"),
            os(window),
            os("--name"),
            os(&name),
        ];
        if dip {
            args.push(os("--dip-steered"));
        }
        seisocc_ok(&args);
    }
    let store = Store::open_any(&zarr).unwrap();
    let attrs = store.volume("coherence_dip").unwrap().attributes().clone();
    assert_eq!(attrs["attribute"]["window"], serde_json::json!([1, 2, 4]));
    assert_eq!(attrs["attribute"]["dip_steered"], true);
    let dip = &attrs["attribute"]["dips"];
    let s = |v: usize| v.to_string();
    let out = common::run_oracle(
        &python,
        "coherence_check.py",
        &[
            raw.as_os_str(),
            os(&s(ni)),
            os(&s(nj)),
            os(&s(ns)),
            os("1"),
            os("2"),
            os("4"),
            os(&dip["max"].to_string()),
            os(&dip["step"].to_string()),
            dir.path().as_os_str(),
        ],
    );
    eprint!("{out}");
    let mut c2 = Vec::new();
    for name in ["semblance", "coherence", "semblance_dip", "coherence_dip"] {
        let want = common::read_f32(&dir.path().join(format!("{name}.f32")));
        let (got, _) = read_volume(&store, name);
        assert_eq!(got.len(), want.len());
        let (mut worst, mut compared) = (0f64, 0usize);
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g.is_nan(), w.is_nan(), "{name} at {k}: {g} vs {w}");
            if w.is_nan() {
                continue;
            }
            assert!((0.0..=1.0).contains(g), "{name} at {k}: {g}");
            worst = worst.max((g - w).abs() as f64);
            compared += 1;
        }
        eprintln!("{name}: worst |seisocc − numpy| {worst:.2e} over {compared} samples");
        // f64 in both, stored as f32: within a few f32 ulps of values ≤ 1.
        assert!(worst < 1e-6, "{name}: {worst}");
        assert_eq!(
            compared,
            (ni * nj - 5) * ns,
            "{name}: NaN only on the invalid traces"
        );
        // The edge cases, by value: invalid centres NaN; the muted zone's inner traces 1.
        assert!(got[at(5, 7, 30)].is_nan() && got[at(9, 12, 0)].is_nan());
        assert_eq!(got[at(4, 12, 5)], 1.0, "{name}: the muted zone");
        if name.starts_with("semblance") {
            c2.push(got);
        } else {
            // C3 ≥ C2 (1ᵀC1 / J ≤ λmax), and steering only raises either.
            let prev = &c2[c2.len() - 1];
            assert!(got
                .iter()
                .zip(prev)
                .all(|(c3, c2)| c3.is_nan() || *c3 >= c2 - 1e-6));
        }
    }
    // Steering helps where the reflectors dip: the mean rises.
    let mean = |v: &[f32]| {
        let f: Vec<f64> = v
            .iter()
            .filter(|x| x.is_finite())
            .map(|&x| x as f64)
            .collect();
        f.iter().sum::<f64>() / f.len() as f64
    };
    assert!(
        mean(&c2[1]) > mean(&c2[0]),
        "{} vs {}",
        mean(&c2[1]),
        mean(&c2[0])
    );
}

#[test]
fn the_layers_fault_is_a_low_coherence_plane_and_feeds_occlusion() {
    let dir = tempfile::tempdir().unwrap();
    let (ni, nx, ns) = (48usize, 48usize, 96usize);
    let zarr = common::synth_store(
        "layers",
        &format!("{ni},{nx},{ns}"),
        &dir.path().join("l.sgy"),
        &dir.path().join("l.zarr"),
        "16",
    );
    seisocc_ok(&[os("attribute"), zarr.as_os_str(), os("coherence")]);
    seisocc_ok(&[os("attribute"), zarr.as_os_str(), os("semblance")]);
    let store = Store::open_any(&zarr).unwrap();
    // src/synth.rs: the far side of x − 0.7 ni + 0.25 (y − 0.5 nx) = 0 is down-thrown by ns/30.
    let side =
        |i: usize, j: usize| i as f64 - 0.7 * ni as f64 + 0.25 * (j as f64 - 0.5 * nx as f64);
    for name in ["coherence", "semblance"] {
        let (c, _) = read_volume(&store, name);
        let (mut on, mut off) = (Vec::new(), Vec::new());
        for i in 2..ni - 2 {
            for j in 2..nx - 2 {
                // The window (±1 trace) straddles the fault where the traces' sides differ.
                let d = side(i, j);
                let straddles = (-1.25..1.25).contains(&d) && {
                    let s0 = d > 0.0;
                    (0..9).any(|n| (side(i + n / 3 - 1, j + n % 3 - 1) > 0.0) != s0)
                };
                // Away: more than 6 traces from the plane.
                let far = d.abs() > 6.0;
                for t in 16..ns - 16 {
                    let v = c[(i * nx + j) * ns + t] as f64;
                    if straddles {
                        on.push(v);
                    } else if far {
                        off.push(v);
                    }
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (m_on, m_off) = (mean(&on), mean(&off));
        eprintln!(
            "{name}: mean {m_on:.3} along the fault ({} samples), {m_off:.3} away ({})",
            on.len(),
            off.len()
        );
        assert!(on.len() > 1000 && off.len() > 10000);
        assert!(
            m_on < m_off - 0.1,
            "{name}: {m_on} along the fault vs {m_off} away"
        );
    }
    // Coherence as occlusion's input, and as the second axis of a render's TF.
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--input"),
        os("coherence"),
        os("--radius"),
        os("2"),
        os("--name"),
        os("occ_coherence"),
    ]);
    let occ = store.volume("occ_coherence").unwrap();
    assert_eq!(occ.attributes()["occlusion"]["input"], "coherence");
    assert_eq!(occ.attributes()["state"], "complete");
    let tf = dir.path().join("tf.json");
    std::fs::write(
        &tf,
        r#"{"polygons": [{"points": [[0, 0], [1, 0], [1, 0.6], [0, 0.6]], "color": [1, 0.2, 0.1], "opacity": 0.8}]}"#,
    )
    .unwrap();
    let png = dir.path().join("c.png");
    seisocc_ok(&[
        os("render"),
        zarr.as_os_str(),
        os("--tf"),
        tf.as_os_str(),
        os("--occlusion"),
        os("coherence"),
        os("--size"),
        os("64x48"),
        os("--device"),
        os("cpu"),
        os("-o"),
        png.as_os_str(),
    ]);
    assert!(png.metadata().unwrap().len() > 100);
}

#[test]
fn coherence_requests_that_cannot_be_met_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let zarr = common::synth_store(
        "channel",
        "12,10,32",
        &dir.path().join("c.sgy"),
        &dir.path().join("c.zarr"),
        "16",
    );
    let refused = |args: &[&str], needle: &str| {
        let mut all = vec![os("attribute"), zarr.as_os_str()];
        all.extend(args.iter().map(|a| os(a)));
        let o = seisocc().args(&all).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    };
    refused(
        &["coherence", "--window", "6,1,1"],
        "larger than the survey",
    );
    refused(
        &["semblance", "--window", "1,5,1"],
        "larger than the survey",
    );
    refused(
        &["coherence", "--window", "1,1,16"],
        "larger than the survey",
    );
    refused(&["coherence", "--window", "1,1"], "IL,XL,T");
    refused(&["coherence", "--window", "1,x,1"], "IL,XL,T");
    refused(&["semblance", "--window=-1,1,1"], "IL,XL,T");
    refused(&["envelope", "--dip-steered"], "coherence and semblance");
    refused(
        &["envelope", "--window", "1,1,1"],
        "coherence and semblance",
    );
    seisocc_ok(&[os("attribute"), zarr.as_os_str(), os("coherence")]);
    refused(&["coherence"], "exists");
    refused(&["semblance", "--name", "amplitude"], "differ");
    seisocc_ok(&[
        os("attribute"),
        zarr.as_os_str(),
        os("coherence"),
        os("--window"),
        os("0,0,0"),
        os("--overwrite"),
    ]);
    // One trace, one sample: J = 1, a window of its own sample, so 1 wherever it is not zero.
    let store = Store::open_any(&zarr).unwrap();
    let (c, _) = read_volume(&store, "coherence");
    assert!(c.iter().all(|&v| v == 1.0));
}
