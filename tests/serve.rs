//! `seisocc serve` against a real server on 127.0.0.1 (port 0): tiles against the store and
//! `seisocc slice`, spectrum and histogram against `seisocc spectrum`'s CSV, picks against the
//! store, bricks decoded by the client's rule, the Zarr view read by zarr-python, and the bad
//! requests, paths, tokens and Host headers the server must refuse.

mod common;
#[path = "common/http.rs"]
mod http;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use bricks::Store;
use common::{os, seisocc_ok, synth_store};
use http::{get, get_with};
use ndarray::Array3;
use seisocc::serve::{ServeOptions, Server};
use seisocc::spectrum::{bin_of, intensity};

struct Fixture {
    _dir: tempfile::TempDir,
    /// Shuffled f32 bricks of 32, 4 levels, with occlusion.
    shuffled: PathBuf,
    /// Unshuffled bricks, occlusion over a region only (so some bricks are not stored).
    plain: PathBuf,
    outside: PathBuf,
    server: Server,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let sgy = dir.path().join("layers.sgy");
        let shuffled = dir.path().join("layers.zarr");
        synth_store("layers", "150,100,160", &sgy, &shuffled, "32");
        seisocc_ok(&[
            os("occlusion"),
            shuffled.as_os_str(),
            os("--radius"),
            os("2"),
        ]);
        let plain = dir.path().join("plain.zarr");
        seisocc_ok(&[
            os("ingest"),
            sgy.as_os_str(),
            os("-o"),
            plain.as_os_str(),
            os("--brick"),
            os("32"),
            os("--no-shuffle"),
        ]);
        seisocc_ok(&[
            os("occlusion"),
            plain.as_os_str(),
            os("--radius"),
            os("2"),
            os("--region"),
            os("100:139,,"),
        ]);
        let outside = dir.path().join("secret.txt");
        std::fs::write(&outside, "outside the store").unwrap();
        std::os::unix::fs::symlink(&outside, plain.join("link")).unwrap();
        let mut options = ServeOptions::new(vec![shuffled.clone(), plain.clone()]);
        options.port = 0;
        let server = Server::start(options).expect("server starts");
        Fixture {
            _dir: dir,
            shuffled,
            plain,
            outside,
            server,
        }
    })
}

fn addr() -> SocketAddr {
    fixture().server.address
}

/// Level `level` of `array` read whole from the store.
fn level_of(store: &Path, array: &str, level: usize) -> Array3<f32> {
    let s = Store::open_any(store).unwrap();
    let v = s.volume(array).unwrap();
    let shape = v.levels()[level].shape;
    v.read_region(level, [0, 0, 0], shape).unwrap()
}

fn same(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// The image of a slice at `level` assembled from its tiles of `size`.
fn slice_image(
    id: &str,
    array: &str,
    axis: &str,
    position: f64,
    level: usize,
    size: usize,
    format: &str,
) -> (usize, usize, Vec<f32>, http::Reply) {
    let url = |tx: usize, ty: usize| {
        format!("/api/stores/{id}/slice/{array}/{axis}/{position}/{level}/{tx}/{ty}?size={size}&format={format}")
    };
    let first = get(addr(), &url(0, 0));
    assert_eq!(
        first.status,
        200,
        "{}",
        String::from_utf8_lossy(&first.body)
    );
    let image: Vec<usize> = first
        .header("x-seisocc-image")
        .unwrap()
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let (w, h) = (image[0], image[1]);
    let mut out = vec![f32::NAN; w * h];
    for ty in 0..h.div_ceil(size) {
        for tx in 0..w.div_ceil(size) {
            let r = get(addr(), &url(tx, ty));
            assert_eq!(r.status, 200);
            let tw: usize = r.header("x-seisocc-width").unwrap().parse().unwrap();
            let th: usize = r.header("x-seisocc-height").unwrap().parse().unwrap();
            let values: Vec<f32> = if format == "u16" {
                let lo: f64 = r.header("x-seisocc-lo").unwrap().parse().unwrap();
                let step: f64 = r.header("x-seisocc-step").unwrap().parse().unwrap();
                r.body
                    .chunks_exact(2)
                    .map(|b| {
                        let q = u16::from_le_bytes([b[0], b[1]]);
                        if q == 0 {
                            f32::NAN
                        } else {
                            (lo + (q - 1) as f64 * step) as f32
                        }
                    })
                    .collect()
            } else {
                r.f32s()
            };
            assert_eq!(values.len(), tw * th);
            for y in 0..th {
                for x in 0..tw {
                    out[(ty * size + y) * w + tx * size + x] = values[y * tw + x];
                }
            }
        }
    }
    (w, h, out, first)
}

#[test]
fn tiles_equal_the_store_on_three_axes_and_two_levels() {
    let f = fixture();
    for array in ["amplitude", "occlusion"] {
        for level in [0, 2] {
            let volume = level_of(&f.shuffled, array, level);
            // Inline 137.4 snaps to 137 (voxel 37); crossline 361 is voxel 61; time 4 ms × 99.
            for (axis, position, a, index0) in [
                ("inline", 137.4, 0, 37usize),
                ("crossline", 361.0, 1, 61),
                ("time", 396.0, 2, 99),
            ] {
                let (w, h, values, first) =
                    slice_image("layers", array, axis, position, level, 64, "f32");
                assert_eq!(first.header("x-seisocc-index").unwrap(), index0.to_string());
                let index = (index0 >> level).min(volume.shape()[a] - 1);
                let (c, r) = [(1, 2), (0, 2), (0, 1)][a];
                assert_eq!((w, h), (volume.shape()[c], volume.shape()[r]), "{axis}");
                for y in 0..h {
                    for x in 0..w {
                        let mut p = [0; 3];
                        (p[a], p[c], p[r]) = (index, x, y);
                        let (got, want) = (values[y * w + x], volume[p]);
                        assert!(
                            same(got, want),
                            "{array} {axis} level {level} ({x}, {y}): {got} vs {want}"
                        );
                    }
                }
                // The u16 form: within half a quantisation step.
                let (_, _, q, r) = slice_image("layers", array, axis, position, level, 256, "u16");
                let step: f64 = r.header("x-seisocc-step").unwrap().parse().unwrap();
                for (got, want) in q.iter().zip(&values) {
                    assert!(
                        (got.is_nan() && want.is_nan())
                            || ((got - want).abs() as f64) <= step * 0.5 + 1e-3 * step.max(1e-6),
                        "{array} {axis} u16: {got} vs {want} (step {step})"
                    );
                }
            }
        }
    }
}

#[test]
fn tiles_colour_as_seisocc_slice_draws_them() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open_any(&f.shuffled).unwrap();
    let range = seisocc::render::slice::slice_range(&store, "amplitude").unwrap();
    for (flag, axis, value) in [
        ("--inline", "inline", "120"),
        ("--crossline", "crossline", "330"),
        ("--time", "time", "200"),
    ] {
        for level in ["0", "1"] {
            let png = dir.path().join(format!("{axis}{level}.png"));
            seisocc_ok(&[
                os("slice"),
                f.shuffled.as_os_str(),
                os(flag),
                os(value),
                os("--level"),
                os(level),
                os("-o"),
                png.as_os_str(),
            ]);
            let decoder =
                png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
            let mut reader = decoder.read_info().unwrap();
            let mut buf = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut buf).unwrap();
            let (w, h, values, _) = slice_image(
                "layers",
                "amplitude",
                axis,
                value.parse().unwrap(),
                level.parse().unwrap(),
                64,
                "f32",
            );
            assert_eq!(
                (w, h),
                (info.width as usize, info.height as usize),
                "{axis} level {level}"
            );
            for (i, v) in values.iter().enumerate() {
                let want = &buf[3 * i..3 * i + 3];
                let got = seisocc::render::slice::slice_colour(
                    *v,
                    range,
                    seisocc::util::colormap::Colormap::Seismic,
                );
                assert_eq!(&got[..], want, "{axis} level {level} pixel {i}");
            }
        }
    }
}

#[test]
fn a_section_along_an_inline_is_that_inline() {
    let f = fixture();
    let volume = level_of(&f.shuffled, "amplitude", 1);
    // Inline 121 at level 1 is voxel 10; crosslines 311..=381 are level-1 voxels 5..=40.
    let r = get(
        addr(),
        "/api/stores/layers/section/amplitude/1/0/0?path=121,311;121,381&size=256",
    );
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let (w, h) = (
        r.header("x-seisocc-width")
            .unwrap()
            .parse::<usize>()
            .unwrap(),
        r.header("x-seisocc-height")
            .unwrap()
            .parse::<usize>()
            .unwrap(),
    );
    assert_eq!((w, h), (36, 80));
    let v = r.f32s();
    for x in 0..w {
        for y in 0..h {
            assert!(
                same(v[y * w + x], volume[[10, 5 + x, y]]),
                "column {x} row {y}"
            );
        }
    }
    // A diagonal runs from trace to trace, one per level spacing.
    let r = get(
        addr(),
        "/api/stores/layers/section/amplitude/0/0/0?path=100,300;140,320&size=64",
    );
    assert_eq!(r.header("x-seisocc-image").unwrap(), "41,160");
    let v0 = level_of(&f.shuffled, "amplitude", 0);
    let v = r.f32s();
    assert!(
        same(v[0], v0[[0, 0, 0]]) && same(v[40], v0[[40, 20, 0]]),
        "ends at the polyline's ends"
    );
}

fn csv_counts(path: &Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn spectrum_and_histogram_equal_seisocc_spectrum() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    for (region, query) in [
        (None, String::new()),
        (
            Some("110:130,320:360,100:400"),
            "&region=110:130,320:360,100:400".to_string(),
        ),
    ] {
        let csv = dir.path().join("s.csv");
        let png = dir.path().join("s.png");
        let mut args = vec![
            os("spectrum"),
            f.shuffled.as_os_str(),
            os("-o"),
            png.as_os_str(),
            os("--csv"),
            csv.as_os_str(),
            os("--bins"),
            os("64"),
        ];
        if let Some(r) = region {
            args.extend([os("--region"), os(r)]);
        }
        seisocc_ok(&args);
        let want = csv_counts(&csv);
        let r = get(
            addr(),
            &format!("/api/stores/layers/spectrum?bins=64{query}"),
        );
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let s = r.json();
        let got: Vec<u64> = s["counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(got, want, "spectrum {region:?}");
        assert!(got.iter().sum::<u64>() > 0);
        // The amplitude histogram over the spectrum's range and bins is its intensity marginal.
        let range = s["range"].as_array().unwrap();
        let h = get(
            addr(),
            &format!(
                "/api/stores/layers/histogram/amplitude?bins=64&range={},{}&level={}{query}",
                range[0], range[1], s["level"]
            ),
        )
        .json();
        let marginal: Vec<u64> = (0..64)
            .map(|i| (0..64).map(|j| want[j * 64 + i]).sum())
            .collect();
        let counts: Vec<u64> = h["counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(counts, marginal, "histogram {region:?}");
    }
}

#[test]
fn voxel_picks_equal_the_store() {
    let f = fixture();
    let amplitude = level_of(&f.shuffled, "amplitude", 0);
    let occlusion = level_of(&f.shuffled, "occlusion", 0);
    let s = get(addr(), "/api/stores/layers/spectrum?bins=128").json();
    let range = s["range"].as_array().unwrap();
    let range = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    let mut batch = Vec::new();
    for (il, xl, t, idx) in [
        (100.0, 300.0, 0.0, [0, 0, 0]),
        (175.2, 357.9, 401.0, [75, 58, 100]),
        (249.0, 399.0, 636.0, [149, 99, 159]),
    ] {
        let p = get(
            addr(),
            &format!("/api/stores/layers/voxel?inline={il}&crossline={xl}&time={t}&bins=128"),
        )
        .json();
        assert_eq!(p["index"], serde_json::json!(idx));
        let a = amplitude[idx];
        let o = occlusion[idx];
        assert_eq!(p["values"]["amplitude"].as_f64().unwrap() as f32, a);
        assert_eq!(p["values"]["occlusion"].as_f64().unwrap() as f32, o);
        assert_eq!(p["bin"]["intensity_bin"], bin_of(intensity(a, range), 128));
        assert_eq!(p["bin"]["occlusion_bin"], bin_of(o as f64, 128));
        batch.push((format!("{il},{xl},{t}"), p));
    }
    let points: Vec<&str> = batch.iter().map(|(q, _)| q.as_str()).collect();
    let b = get(
        addr(),
        &format!(
            "/api/stores/layers/voxels?bins=128&points={}",
            points.join(";")
        ),
    )
    .json();
    for (i, (_, p)) in batch.iter().enumerate() {
        assert_eq!(&b["points"][i], p, "batch pick {i}");
    }
}

#[test]
fn bricks_decode_to_the_stores_bricks() {
    let f = fixture();
    for (id, path, array) in [
        ("layers", &f.shuffled, "amplitude"),
        ("plain", &f.plain, "amplitude"),
        ("plain", &f.plain, "occlusion"),
    ] {
        let store = Store::open_any(path).unwrap();
        let volume = store.volume(array).unwrap();
        let mut stored = 0;
        let mut empty = 0;
        for level in 0..2 {
            let grid = volume.levels()[level];
            for b in grid.all_bricks() {
                let url = format!(
                    "/api/stores/{id}/brick/{array}/{level}/{}/{}/{}",
                    b[0], b[1], b[2]
                );
                let r = get_with(addr(), &url, &[("Accept-Encoding", "zstd")]);
                let Some(want) = volume.read_brick(level, b).unwrap() else {
                    assert_eq!(r.status, 204, "{url}");
                    empty += 1;
                    continue;
                };
                stored += 1;
                assert_eq!(r.status, 200, "{url}");
                assert_eq!(r.header("content-encoding"), Some("zstd"));
                let raw = zstd::decode_all(&r.body[..]).unwrap();
                let element: usize = r.header("x-seisocc-shuffle").unwrap().parse().unwrap();
                let mut bytes = vec![0u8; raw.len()];
                if element > 0 {
                    bricks::shuffle::unshuffle(&raw, &mut bytes, element);
                } else {
                    bytes.copy_from_slice(&raw);
                }
                let n = grid.brick;
                let values: Vec<f32> = bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                assert_eq!(values.len(), n * n * n);
                for ((i, j, k), w) in want.indexed_iter() {
                    assert!(same(values[(i * n + j) * n + k], *w), "{url} ({i},{j},{k})");
                }
                // Revalidation by content.
                let etag = r.header("etag").unwrap().to_string();
                assert_eq!(
                    get_with(addr(), &url, &[("If-None-Match", &etag)]).status,
                    304
                );
                // Without zstd accepted: the decompressed bytes.
                let plain = get(addr(), &url);
                assert_eq!(plain.header("content-encoding"), None);
                assert_eq!(plain.body, raw);
                // For display: u16 over the array's range, within half a step of each voxel.
                let r = get_with(
                    addr(),
                    &format!("{url}?format=u16"),
                    &[("Accept-Encoding", "zstd")],
                );
                assert_eq!(r.status, 200, "{url}?format=u16");
                let enc: serde_json::Value =
                    serde_json::from_str(r.header("x-seisocc-encoding").unwrap()).unwrap();
                assert_eq!(enc["type"], "u16");
                let (lo, step) = (enc["lo"].as_f64().unwrap(), enc["step"].as_f64().unwrap());
                assert_eq!(r.header("x-seisocc-shuffle"), Some("2"));
                let raw = zstd::decode_all(&r.body[..]).unwrap();
                let mut bytes = vec![0u8; raw.len()];
                bricks::shuffle::unshuffle(&raw, &mut bytes, 2);
                assert_eq!(bytes.len(), 2 * n * n * n);
                let check_u16 = |bytes: &[u8], m: usize, want: &ndarray::Array3<f32>, what| {
                    for ((i, j, k), w) in want.indexed_iter() {
                        let at = 2 * ((i * m + j) * m + k);
                        let q = u16::from_le_bytes([bytes[at], bytes[at + 1]]);
                        if w.is_finite() {
                            let v = lo + (q as f64 - 1.0) * step;
                            assert!(
                                q > 0 && (v - *w as f64).abs() <= 0.5001 * step,
                                "{url} {what} ({i},{j},{k})"
                            );
                        } else {
                            assert_eq!(q, 0, "{url} {what} ({i},{j},{k}): invalid is 0");
                        }
                    }
                };
                check_u16(&bytes, n, &want, "u16");
                // With its apron: (n + 1)³, the brick and its upper neighbours' first voxels.
                let r = get_with(
                    addr(),
                    &format!("{url}?format=u16&apron=1"),
                    &[("Accept-Encoding", "zstd")],
                );
                assert_eq!(r.status, 200, "{url}?format=u16&apron=1");
                assert_eq!(r.header("x-seisocc-apron"), Some("1"));
                let raw = zstd::decode_all(&r.body[..]).unwrap();
                let mut bytes = vec![0u8; raw.len()];
                bricks::shuffle::unshuffle(&raw, &mut bytes, 2);
                assert_eq!(bytes.len(), 2 * (n + 1).pow(3));
                let start = b.map(|x| x * n);
                let size = [0, 1, 2].map(|a| (start[a] + n + 1).min(grid.shape[a]) - start[a]);
                let region = volume.read_region(level, start, size).unwrap();
                check_u16(&bytes, n + 1, &region, "u16 with its apron");
            }
        }
        assert!(stored > 0, "{id} {array}: no stored brick");
        if array == "occlusion" {
            assert!(
                empty > 0,
                "occlusion over a region leaves bricks unstored (204)"
            );
        }
    }
}

#[test]
fn bad_requests_get_4xx_naming_the_field() {
    fixture();
    let cases = [
        ("/api/stores/nope", 404, "store"),
        (
            "/api/stores/layers/slice/nope/inline/120/0/0/0",
            404,
            "array",
        ),
        (
            "/api/stores/layers/slice/amplitude/diagonal/120/0/0/0",
            400,
            "axis",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/120/9/0/0",
            400,
            "level",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/120/0/7/0",
            400,
            "tx",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/120/0/0/99",
            400,
            "ty",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/5000/0/0/0",
            400,
            "position",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/1e9999/0/0/0",
            400,
            "position",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/abc/0/0/0",
            400,
            "position",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/120/-1/0/0",
            400,
            "level",
        ),
        // A neighbourhood no brick's halo can hold (it once ran for ever).
        (
            "/api/stores/layers/mappings?radius=9999999999999999999",
            400,
            "radius",
        ),
        ("/api/stores/layers/mappings?radius=129", 400, "radius"),
        (
            "/api/stores/layers/slice/amplitude/inline/120/0/0/0?size=5000",
            400,
            "size",
        ),
        (
            "/api/stores/layers/slice/amplitude/inline/120/0/0/0?format=png",
            400,
            "format",
        ),
        ("/api/stores/layers/brick/amplitude/0/99/0/0", 400, "i"),
        ("/api/stores/layers/brick/amplitude/0/0/0/x", 400, "k"),
        (
            "/api/stores/layers/brick/amplitude/0/0/0/0?format=png",
            400,
            "format",
        ),
        (
            "/api/stores/layers/brick/amplitude/0/0/0/0?apron=1",
            400,
            "apron",
        ),
        (
            "/api/stores/layers/brick/amplitude/0/0/0/0?format=u16&apron=2",
            400,
            "apron",
        ),
        ("/api/stores/layers/histogram/amplitude?bins=0", 400, "bins"),
        (
            "/api/stores/layers/histogram/amplitude?bins=100000",
            400,
            "bins",
        ),
        (
            "/api/stores/layers/histogram/amplitude?range=3,1",
            400,
            "range",
        ),
        ("/api/stores/layers/spectrum?region=1:2:3", 400, "region"),
        (
            "/api/stores/layers/spectrum?region=9000:9100,,",
            400,
            "region",
        ),
        ("/api/stores/layers/spectrum?name=amplitude", 404, "name"),
        (
            "/api/stores/layers/voxel?inline=120&crossline=20",
            400,
            "time",
        ),
        (
            "/api/stores/layers/voxel?inline=120&crossline=nan&time=4",
            400,
            "crossline",
        ),
        ("/api/stores/layers/voxels?points=1,2", 400, "points"),
        (
            "/api/stores/layers/section/amplitude/0/0/0?path=120,20",
            400,
            "path",
        ),
        ("/api/stores/layers/percentiles/amplitude?p=101", 400, "p"),
        ("/api/nothing", 404, "path"),
    ];
    for (url, status, field) in cases {
        let r = get(addr(), url);
        assert_eq!(
            r.status,
            status,
            "{url}: {}",
            String::from_utf8_lossy(&r.body)
        );
        assert_eq!(r.json()["field"], field, "{url}");
    }
    let huge = format!("/api/stores/layers/voxels?points={}", "1,2,3;".repeat(4000));
    let r = get(addr(), &huge);
    assert_eq!((r.status, r.json()["field"].as_str()), (414, Some("query")));
    let many = format!(
        "/api/stores/layers/voxels?points={}",
        "101,1,0;".repeat(4097)
    );
    let r = get(addr(), &many);
    assert!(r.status == 400 || r.status == 414, "{}", r.status);
}

#[test]
fn paths_that_leave_the_store_are_refused() {
    let f = fixture();
    assert_eq!(get(addr(), "/zarr/plain/zarr.json").status, 200);
    for url in [
        "/zarr/plain/../layers/zarr.json",
        "/zarr/plain/amplitude/../../layers/zarr.json",
        "/zarr/plain/%2e%2e/layers/zarr.json",
        "/zarr/plain/amplitude/%2E%2E/%2e%2e/secret.txt",
        "/zarr/plain//etc/passwd",
        "/zarr/plain/%2Fetc%2Fpasswd",
        "/zarr/plain/amplitude%2F..%2F..%2Fsecret.txt",
        "/zarr/plain/..%5C..%5Csecret.txt",
        "/zarr/plain/link",
    ] {
        let r = get(addr(), url);
        assert!((400..500).contains(&r.status), "{url}: {}", r.status);
        assert!(
            !String::from_utf8_lossy(&r.body).contains("outside the store"),
            "{url} leaked {}",
            f.outside.display()
        );
    }
    assert_eq!(
        get(addr(), "/zarr/plain/link").status,
        403,
        "a symlink out of the store"
    );
}

#[test]
fn the_host_header_must_name_the_server() {
    fixture();
    for host in ["evil.example", "evil.example:80", "127.0.0.1.evil.example"] {
        let r = get_with(addr(), "/api/stores", &[("Host", host)]);
        assert_eq!(
            (r.status, r.json()["field"].as_str()),
            (403, Some("host")),
            "{host}"
        );
    }
    let port = addr().port();
    for host in [format!("localhost:{port}"), format!("127.0.0.1:{port}")] {
        assert_eq!(
            get_with(addr(), "/api/stores", &[("Host", &host)]).status,
            200,
            "{host}"
        );
    }
}

#[test]
fn beyond_loopback_a_token_is_required() {
    let f = fixture();
    let mut options = ServeOptions::new(vec![f.plain.clone()]);
    options.port = 0;
    options.bind = "0.0.0.0".parse().unwrap();
    let server = Server::start(options).unwrap();
    let token = server.token.clone().expect("a token is generated");
    assert!(token.len() >= 32 && server.url.contains(&token));
    let a: SocketAddr = format!("127.0.0.1:{}", server.address.port())
        .parse()
        .unwrap();
    let missing = get(a, "/api/stores");
    assert_eq!(
        (missing.status, missing.json()["field"].as_str()),
        (401, Some("token"))
    );
    assert_eq!(get(a, "/api/stores?token=wrong").status, 401);
    assert_eq!(
        get_with(
            a,
            "/zarr/plain/zarr.json",
            &[("Authorization", "Bearer nope")]
        )
        .status,
        401
    );
    let page = get(a, &format!("/?token={token}"));
    assert_eq!(page.status, 200);
    let cookie = page
        .header("set-cookie")
        .expect("the page gets the token as a cookie");
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"));
    let cookie = cookie.split(';').next().unwrap().to_string();
    assert_eq!(
        get_with(a, "/api/stores", &[("Cookie", &cookie)]).status,
        200
    );
    assert_eq!(
        get_with(
            a,
            "/api/stores",
            &[("Authorization", &format!("Bearer {token}"))]
        )
        .status,
        200
    );
    // A DNS name that is not the machine's is refused even with the token.
    assert_eq!(
        get_with(
            a,
            &format!("/api/stores?token={token}"),
            &[("Host", "rebind.example")]
        )
        .status,
        403
    );
}

#[test]
fn zarr_python_reads_the_zarr_view() {
    let f = fixture();
    let Some(python) = common::oracle_python("zarr_python_reads_the_zarr_view", "aiohttp") else {
        return;
    };
    let base = format!("http://{}/zarr", addr());
    let out = common::run_oracle(
        &python,
        "serve_zarr_check.py",
        &[
            os(&base),
            os("layers"),
            f.shuffled.as_os_str(),
            os("plain"),
            f.plain.as_os_str(),
        ],
    );
    assert!(out.contains("arrays equal:"), "{out}");
}

#[test]
fn zarr_files_go_as_stored_with_their_lengths_and_ranges() {
    let f = fixture();
    let file = std::fs::read(f.plain.join("amplitude/0/c.0.0.0")).unwrap();
    let target = "/zarr/plain/amplitude/0/c.0.0.0";
    // Range readers size a shard from its length, so a file is never re-encoded in transit.
    let r = get_with(
        addr(),
        target,
        &[("Accept-Encoding", "gzip, deflate, br, zstd")],
    );
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-encoding"), None);
    assert_eq!(
        r.header("content-length"),
        Some(file.len().to_string().as_str())
    );
    assert_eq!(r.body, file);
    let r = get_with(
        addr(),
        target,
        &[("Accept-Encoding", "gzip, zstd"), ("Range", "bytes=-20")],
    );
    assert_eq!(r.status, 206);
    let n = file.len();
    assert_eq!(
        r.header("content-range").unwrap(),
        format!("bytes {}-{}/{n}", n - 20, n - 1)
    );
    assert_eq!(r.body, file[n - 20..]);
}

#[test]
fn neuroglancer_draws_the_zarr_view_as_we_do() {
    let f = fixture();
    let Some(python) =
        common::browser_oracle("neuroglancer_draws_the_zarr_view_as_we_do", "neuroglancer")
    else {
        return;
    };
    // The oracle starts `seisocc serve` itself, with CORS for neuroglancer's origin.
    let out = common::repo_root().join("target/serve-browser");
    let text = common::run_oracle(
        &python,
        "serve_neuroglancer.py",
        &[
            os(env!("CARGO_BIN_EXE_seisocc")),
            f.shuffled.as_os_str(),
            f.plain.as_os_str(),
            out.as_os_str(),
        ],
    );
    assert!(text.contains("neuroglancer checks passed"), "{text}");
}

#[test]
fn the_page_works_in_a_real_browser() {
    fixture();
    let Some(python) = common::browser_oracle("the_page_works_in_a_real_browser", "playwright")
    else {
        return;
    };
    // Screenshots are kept as CI artifacts under target/.
    let out = common::repo_root().join("target/serve-browser");
    let url = format!("http://{}/", addr());
    let out_text = common::run_oracle(&python, "serve_browser.py", &[os(&url), out.as_os_str()]);
    assert!(out_text.contains("browser checks passed"), "{out_text}");
}
