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

/// `seisocc render` with `extra` flags (160×120 and no outline unless they say otherwise);
/// its stats.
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
    // The raycaster's picture alone (the outline has its own test); `--frame` keeps it.
    if !extra.contains(&"--frame") {
        args.push(os("--no-frame"));
    }
    args.extend(extra.iter().filter(|&&s| s != "--frame").map(|s| os(s)));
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
    buf.truncate(info.buffer_size());
    // A browser's canvas saves RGBA (opaque): its alpha is dropped.
    if info.color_type == png::ColorType::Rgba {
        buf = buf.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    } else {
        assert_eq!(info.color_type, png::ColorType::Rgb);
    }
    (info.width as usize, info.height as usize, buf)
}

/// The synthetic channel's voxels (src/synth.rs, `channel_trace`): (inline, crossline, sample)
/// indices inside the meandering tube, its elliptic section scaled by `scale` (1: the channel;
/// ½: its core, farther than the occlusion mask's reach from the noise around it).
pub fn channel_voxels(dims: [usize; 3], scale: f64) -> Vec<[usize; 3]> {
    let [ni, nx, ns] = dims.map(|d| d as f64);
    let (half_w, half_h) = ((nx / 16.0).max(2.0), (ns / 24.0).max(2.0));
    let mut out = Vec::new();
    for il in 0..dims[0] {
        let phase = std::f64::consts::TAU * il as f64 / (ni / 1.5).max(1.0);
        let (cx, ct) = (
            nx / 2.0 + nx / 5.0 * phase.sin(),
            ns / 2.0 + ns / 12.0 * (phase / 2.0).sin(),
        );
        for xl in 0..dims[1] {
            for t in 0..dims[2] {
                let (dx, dt) = ((xl as f64 - cx) / half_w, (t as f64 - ct) / half_h);
                if dx * dx + dt * dt <= scale * scale {
                    out.push([il, xl, t]);
                }
            }
        }
    }
    out
}

/// The pixels of a `size` picture that a TF drew on: farther than 45 levels from the
/// renderers' background ([0.08, 0.08, 0.1]) in some channel, as a sample of opacity ≥ 0.2 is.
pub fn drawn(png: &Path, size: (usize, usize)) -> Vec<bool> {
    let (w, h, rgb) = png_rgb(png);
    assert_eq!((w, h), size, "{}", png.display());
    let bg = [20i32, 20, 26];
    rgb.chunks(3)
        .map(|p| (0..3).any(|c| (p[c] as i32 - bg[c]).abs() > 45))
        .collect()
}

/// Where the channel lies in a picture: the pixels its voxel centres project to (its
/// footprint) and its core's; "near" it is within 2 pixels of the footprint.
pub struct ChannelCheck {
    w: usize,
    h: usize,
    footprint: Vec<bool>,
    core: Vec<bool>,
}

impl ChannelCheck {
    /// The channel of a `dims` store in the page's map view (straight down from far away, a
    /// narrow field of view) of a `w` × `h` picture.
    pub fn map_view(store: &Path, dims: [usize; 3], w: usize, h: usize) -> ChannelCheck {
        use seisocc::render::{Camera, Frame, RenderOptions, Scene};
        let scene = Scene::open(store, None, 1.0, 1 << 28).unwrap();
        let opts = RenderOptions {
            width: w,
            height: h,
            camera: Camera {
                azimuth: 0.0,
                elevation: 90.0,
                distance: 30.0,
                fov: 4.0,
            },
            ..RenderOptions::default()
        };
        ChannelCheck::new(dims, &Frame::new(&scene, &opts), scene.spacing, w, h)
    }

    pub fn new(
        dims: [usize; 3],
        frame: &seisocc::render::Frame,
        spacing: [f64; 3],
        w: usize,
        h: usize,
    ) -> ChannelCheck {
        let project = |voxels: Vec<[usize; 3]>| {
            let mut f = vec![false; w * h];
            for v in voxels {
                let p = [0, 1, 2].map(|a| (v[a] as f64 + 0.5) * spacing[a]);
                if let Some((x, y)) = frame.project(p, w, h) {
                    let (x, y) = (x as isize, y as isize);
                    if (0..w as isize).contains(&x) && (0..h as isize).contains(&y) {
                        f[y as usize * w + x as usize] = true;
                    }
                }
            }
            f
        };
        ChannelCheck {
            w,
            h,
            footprint: project(channel_voxels(dims, 1.0)),
            core: project(channel_voxels(dims, 0.5)),
        }
    }

    pub fn footprint_px(&self) -> usize {
        self.footprint.iter().filter(|&&b| b).count()
    }

    /// The fractions of the footprint and of the core that `opaque` covers.
    pub fn covers(&self, opaque: &[bool]) -> (f64, f64) {
        let of = |f: &[bool]| {
            let n = f.iter().filter(|&&b| b).count().max(1);
            (0..f.len()).filter(|&i| f[i] && opaque[i]).count() as f64 / n as f64
        };
        (of(&self.footprint), of(&self.core))
    }

    /// The fraction of `opaque` pixels near the channel.
    pub fn inside(&self, opaque: &[bool]) -> f64 {
        let (w, h) = (self.w as isize, self.h as isize);
        let near = |i: usize| {
            let (x, y) = ((i % self.w) as isize, (i / self.w) as isize);
            (-2..=2).any(|dy| {
                (-2..=2).any(|dx| {
                    let (a, b) = (x + dx, y + dy);
                    (0..w).contains(&a)
                        && (0..h).contains(&b)
                        && self.footprint[(b * w + a) as usize]
                })
            })
        };
        let n = opaque.iter().filter(|&&b| b).count().max(1);
        (0..opaque.len()).filter(|&i| opaque[i] && near(i)).count() as f64 / n as f64
    }
}
