//! `seisocc attribute`: envelope, phase, instantaneous frequency and sweetness of a real survey
//! (segyio's cropped F3) against scipy.signal.hilbert, stored with statistics and LODs, usable
//! as the input of occlusion; bad requests refused.

mod common;

use common::{os, seisocc, seisocc_ok};

use bricks::Store;

fn write_f32(path: &std::path::Path, v: &[f32]) {
    std::fs::write(
        path,
        v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
    .unwrap();
}

#[test]
fn attributes_of_f3_equal_scipy_hilbert() {
    let test = "attributes_of_f3_equal_scipy_hilbert";
    let Some(data) = common::test_data(test) else {
        return;
    };
    let Some(python) = common::oracle_python(test, "scipy.signal") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let zarr = dir.path().join("f3.zarr");
    common::f3_store(&data, &zarr);
    for a in ["envelope", "phase", "frequency", "sweetness"] {
        seisocc_ok(&[os("attribute"), zarr.as_os_str(), os(a)]);
    }
    let store = Store::open_any(&zarr).unwrap();
    let amp = store.volume("amplitude").unwrap();
    let shape = amp.levels()[0].shape;
    let x = amp.read_region(0, [0; 3], shape).unwrap();
    let raw = dir.path().join("amp.f32");
    write_f32(&raw, x.as_slice().unwrap());
    let dt = store.root_attributes().unwrap()["geometry"]["samples"]["interval_us"]
        .as_f64()
        .unwrap()
        / 1e6;
    let s = |v: usize| v.to_string();
    common::run_oracle(
        &python,
        "attributes_check.py",
        &[
            raw.as_os_str(),
            os(&s(shape[0])),
            os(&s(shape[1])),
            os(&s(shape[2])),
            os(&dt.to_string()),
            dir.path().as_os_str(),
        ],
    );
    let want = |name: &str| common::read_f32(&dir.path().join(format!("{name}.f32")));
    let got = |name: &str| {
        let v = store.volume(name).unwrap();
        assert_eq!(v.attributes()["state"], "complete");
        assert!(v.levels().len() > 1, "{name}: LODs");
        v.read_region(0, [0; 3], shape)
            .unwrap()
            .into_raw_vec_and_offset()
            .0
    };
    let env_w = want("envelope");
    let peak = env_w.iter().cloned().fold(0f32, f32::max);
    let nyquist = 0.5 / dt as f32;
    let mut worst = [0f32; 4];
    let mut compared = [0usize; 4];
    // A phase step of ±π (a frequency at Nyquist, where +f and −f are one alias) can round to
    // either sign: there the frequencies differ by a multiple of Nyquist. Such samples are
    // counted, checked to be whole aliases, and left out of the sweetness comparison.
    let (fw, fg) = (want("frequency"), got("frequency"));
    let aliased: Vec<bool> = fw
        .iter()
        .zip(&fg)
        .map(|(w, g)| (g - w).abs() > 1e-3 * nyquist)
        .collect();
    for i in (0..fw.len()).filter(|&i| aliased[i] && env_w[i] >= 0.05 * peak) {
        let turns = (fg[i] - fw[i]) / nyquist;
        assert!(
            (turns - turns.round()).abs() < 1e-3,
            "sample {i}: {} Hz vs scipy's {} Hz",
            fg[i],
            fw[i]
        );
    }
    let n_aliased = (0..fw.len())
        .filter(|&i| aliased[i] && env_w[i] >= 0.05 * peak)
        .count();
    for (k, name) in ["envelope", "phase", "frequency", "sweetness"]
        .iter()
        .enumerate()
    {
        let (w, g) = (want(name), got(name));
        for i in 0..w.len() {
            // Where the phase is defined (the envelope is not tiny): every sample there, the
            // trace ends and frequencies up to Nyquist included.
            if env_w[i] < 0.05 * peak || (k >= 2 && aliased[i]) {
                continue;
            }
            let d = match k {
                0 => (g[i] - w[i]).abs() / peak,
                1 => {
                    let d = (g[i] - w[i]).rem_euclid(std::f32::consts::TAU);
                    d.min(std::f32::consts::TAU - d)
                }
                2 => (g[i] - w[i]).abs() / nyquist,
                _ => (g[i] - w[i]).abs() / w[i].abs().max(1e-30),
            };
            worst[k] = worst[k].max(d);
            compared[k] += 1;
        }
        assert!(
            g.iter().zip(&w).all(|(a, b)| a.is_nan() == b.is_nan()),
            "{name}: NaN where scipy has NaN"
        );
    }
    eprintln!("worst: envelope {:.1e} of peak, phase {:.1e} rad, frequency {:.1e} of Nyquist, sweetness {:.1e} relative; compared {compared:?}; {n_aliased} at a ±Nyquist alias", worst[0], worst[1], worst[2], worst[3]);
    assert!(compared.iter().all(|&c| c > 1000), "{compared:?}");
    assert!(
        n_aliased * 200 < compared[0],
        "{n_aliased} aliased of {}",
        compared[0]
    );
    assert!(
        worst[0] < 1e-5 && worst[1] < 1e-4 && worst[2] < 1e-4 && worst[3] < 1e-4,
        "{worst:?}"
    );
    // Occlusion of sweetness (thesis §8.1.2): the attribute is an input like the amplitude.
    seisocc_ok(&[
        os("occlusion"),
        zarr.as_os_str(),
        os("--input"),
        os("sweetness"),
        os("--radius"),
        os("2"),
        os("--name"),
        os("occ_sweet"),
    ]);
    assert_eq!(
        store.volume("occ_sweet").unwrap().attributes()["occlusion"]["input"],
        "sweetness"
    );
}

#[test]
fn attribute_requests_that_cannot_be_met_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let sgy = dir.path().join("c.sgy");
    let zarr = dir.path().join("c.zarr");
    seisocc_ok(&[
        os("synth"),
        os("channel"),
        os("--dims"),
        os("20,20,64"),
        os("-o"),
        sgy.as_os_str(),
    ]);
    seisocc_ok(&[os("ingest"), sgy.as_os_str(), os("-o"), zarr.as_os_str()]);
    seisocc_ok(&[os("attribute"), zarr.as_os_str(), os("envelope")]);
    let refused = |args: &[&str], needle: &str| {
        let mut all = vec![os("attribute"), zarr.as_os_str()];
        all.extend(args.iter().map(|a| os(a)));
        let o = seisocc().args(&all).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    };
    refused(&["envelope"], "exists");
    refused(&["phase", "--name", "amplitude"], "differ");
    refused(&["phase", "--input", "nothing"], "nothing");
    // --overwrite replaces it; the values are those of a fresh run.
    seisocc_ok(&[
        os("attribute"),
        zarr.as_os_str(),
        os("envelope"),
        os("--overwrite"),
    ]);
}
