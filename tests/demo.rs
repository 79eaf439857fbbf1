//! `seisocc demo` runs the whole pipeline on a small synthetic survey: every step's file is
//! written, its report names each step, and it ends with the `seisocc serve` command.

mod common;

use common::{os, seisocc_ok};

#[test]
fn the_demo_runs_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let text = seisocc_ok(&[
        os("demo"),
        os("--dims"),
        os("64,64,128"),
        os("--dir"),
        out.as_os_str(),
    ]);
    for file in [
        "channel.sgy",
        "channel.zarr/zarr.json",
        "spectrum.png",
        "spectrum.csv",
        "channel.vdb",
        "occlusion.sgy",
        "channel_2d.png",
        "channel_1d.png",
        "channel_2d_quality16.png",
        "channel_iso.png",
        "inline_amplitude.png",
        "inline_occlusion.png",
    ] {
        let f = out.join(file);
        assert!(
            f.metadata().is_ok_and(|m| m.len() > 0),
            "{file} missing:\n{text}"
        );
    }
    assert!(
        std::fs::read_dir(out.join("mappings")).unwrap().count() > 0,
        "no mapping thumbnails:\n{text}"
    );
    for step in [
        "channel_iso.png",
        "pixels on the surface",
        "seisocc serve",
        "eigenstructure coherence",
        "every checksum holds",
    ] {
        assert!(text.contains(step), "'{step}' not in:\n{text}");
    }
}
