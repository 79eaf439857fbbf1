//! Stores and renders shared by the render tests: a blob survey, the synthetic channel, a
//! `seisocc render` run returning its stats, and PNG decoding.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use crate::common::{seisocc, seisocc_ok};
use serde_json::Value;

pub use crate::common::os;

/// A 128³ volume of zeros with one bright 32³ blob (value 1) filling 2×2×2 of its 16³ bricks,
/// as a store: 512 bricks, 8 holding the blob. Visible under the TF below: those 8 and their
/// lower neighbours, whose trilinear samples reach the blob's first voxels (27); loaded: those
/// and the upper neighbours their samples reach (64, 12.5%).
pub fn blobs(dir: &Path) -> PathBuf {
    let n = 128usize;
    let mut v = vec![0f32; n * n * n];
    for i in 48..80 {
        for j in 48..80 {
            for k in 48..80 {
                v[(i * n + j) * n + k] = 1.0;
            }
        }
    }
    let raw = dir.join("blobs.f32");
    std::fs::write(
        &raw,
        v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
    .unwrap();
    let zarr = dir.join("blobs.zarr");
    seisocc_ok(&[
        os("import-raw"),
        raw.as_os_str(),
        os("--dims"),
        os("128,128,128"),
        os("--brick"),
        os("16"),
        os("-o"),
        zarr.as_os_str(),
    ]);
    zarr
}

/// A TF for the blobs: transparent below intensity 0.5 (the zeros), half opaque grey above.
pub fn bright_tf(dir: &Path) -> PathBuf {
    let tf = dir.join("bright.json");
    std::fs::write(
        &tf,
        r#"{"colormap": "greys", "opacity": [[0.0, 0.0], [0.5, 0.0], [0.6, 0.5], [1.0, 0.5]]}"#,
    )
    .unwrap();
    tf
}

/// The synthetic channel survey of `dims` ingested with bricks of `brick`, in `dir`.
pub fn channel_store(dir: &Path, dims: &str, brick: &str) -> PathBuf {
    crate::common::synth_store(
        "channel",
        dims,
        &dir.join("c.sgy"),
        &dir.join("c.zarr"),
        brick,
    )
}

pub fn render(zarr: &Path, out: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        os("render"),
        zarr.as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--json"),
    ];
    if !extra.contains(&"--size") {
        args.extend([os("--size"), os("160x120")]);
    }
    args.extend(extra.iter().map(|s| os(s)));
    let o = seisocc().args(&args).output().unwrap();
    assert!(
        o.status.success(),
        "render {extra:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

pub fn png_rgb(path: &Path) -> (usize, usize, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width as usize, info.height as usize, buf)
}
