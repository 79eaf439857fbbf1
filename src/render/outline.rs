//! The survey's outline over a picture, so that every view says where it looks: the box's
//! twelve edges and, on one edge per axis (the one that projects farthest out from the box's
//! centre), ticks in survey units — inline and crossline numbers, time in ms — with the axis's
//! name. Drawn after the march, the same on the CPU and the GPU picture (`--no-frame` omits it).

use super::camera::Frame;
use super::options::Image;
use super::vector::V3;
use crate::store::axes::SurveyAxis;
use crate::util::font;
use crate::util::ticks::{format_tick, nice_ticks};

const EDGE: [u8; 3] = [170, 175, 190];
const TEXT: [u8; 3] = [235, 235, 240];
/// How much of an edge's colour covers the picture under it.
const EDGE_ALPHA: f32 = 0.6;

/// Draws the outline of the survey (`axes`, level 0) seen through `frame` over `image`.
pub fn draw_outline(image: &mut Image, frame: &Frame, axes: &[SurveyAxis; 3]) {
    let (w, h) = (image.width, image.height);
    let e = frame.extent;
    let Some(centre) = frame.project(e.map(|x| x / 2.0), w, h) else {
        return;
    };
    for a in 0..3 {
        // The four edges along axis a: the other two axes at either end. The labelled one
        // shows the most ticks inside the picture, then lies farthest out from the centre.
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let mut best: Option<((usize, f64), V3)> = None;
        for (fb, fc) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let mut p0 = [0.0; 3];
            p0[b] = fb * e[b];
            p0[c] = fc * e[c];
            let mut p1 = p0;
            p1[a] = e[a];
            let (Some(s0), Some(s1)) = (frame.project(p0, w, h), frame.project(p1, w, h)) else {
                continue;
            };
            line(image, s0, s1, EDGE, EDGE_ALPHA);
            let mid = ((s0.0 + s1.0) / 2.0, (s0.1 + s1.1) / 2.0);
            let shown = ticks(frame, &axes[a], a, p0, w, h)
                .iter()
                .filter(|(_, p, _)| {
                    (10.0..w as f64 - 10.0).contains(&p.0) && (10.0..h as f64 - 10.0).contains(&p.1)
                })
                .count();
            let score = (shown, (mid.0 - centre.0).hypot(mid.1 - centre.1));
            if best.is_none_or(|(s, _)| score.0 > s.0 || (score.0 == s.0 && score.1 > s.1)) {
                best = Some((score, p0));
            }
        }
        if let Some((_, start)) = best {
            label_axis(image, frame, &axes[a], a, start, centre);
        }
    }
}

/// The ticks of axis `a` along the edge from `start`: value, pixel, label.
fn ticks(
    frame: &Frame,
    axis: &SurveyAxis,
    a: usize,
    start: V3,
    w: usize,
    h: usize,
) -> Vec<(f64, (f64, f64), String)> {
    if axis.count == 0 {
        return Vec::new();
    }
    let (v0, v1) = (axis.value(0), axis.value(axis.count - 1));
    let (values, step) = nice_ticks(v0.min(v1), v0.max(v1), 5);
    values
        .into_iter()
        .filter_map(|t| Some((t, at(frame, axis, a, start, t, w, h)?, format_tick(t, step))))
        .collect()
}

/// Survey coordinate `v` of axis `a` → its pixel on the edge from `start` (voxel centres at
/// (i + ½)·spacing).
fn at(
    frame: &Frame,
    axis: &SurveyAxis,
    a: usize,
    start: V3,
    v: f64,
    w: usize,
    h: usize,
) -> Option<(f64, f64)> {
    let mut p = start;
    p[a] = ((v - axis.first) / axis.step + 0.5) / axis.count as f64 * frame.extent[a];
    frame.project(p, w, h)
}

/// Ticks and the name of axis `a` along the edge from `start`.
fn label_axis(
    image: &mut Image,
    frame: &Frame,
    axis: &SurveyAxis,
    a: usize,
    start: V3,
    centre: (f64, f64),
) {
    let (w, h) = (image.width, image.height);
    let outward = |p: (f64, f64)| {
        let (dx, dy) = (p.0 - centre.0, p.1 - centre.1);
        let n = dx.hypot(dy).max(1e-9);
        (dx / n, dy / n)
    };
    for (_, p, label) in ticks(frame, axis, a, start, w, h) {
        let d = outward(p);
        line(image, p, (p.0 + 5.0 * d.0, p.1 + 5.0 * d.1), TEXT, 1.0);
        text_at(image, (p.0 + 14.0 * d.0, p.1 + 14.0 * d.1), &label);
    }
    let name = match axis.name {
        "time" => "time (ms)",
        "depth" => "depth (m)",
        other => other,
    };
    let middle = (axis.value(0) + axis.value(axis.count.saturating_sub(1))) / 2.0;
    if let Some(p) = at(frame, axis, a, start, middle, w, h) {
        let d = outward(p);
        text_at(image, (p.0 + 30.0 * d.0, p.1 + 30.0 * d.1), name);
    }
}

/// A line from `a` to `b` (pixels), `alpha` of `rgb` over the picture, clipped to it.
fn line(image: &mut Image, a: (f64, f64), b: (f64, f64), rgb: [u8; 3], alpha: f32) {
    let steps = (b.0 - a.0)
        .abs()
        .max((b.1 - a.1).abs())
        .ceil()
        .clamp(1.0, 1e5) as usize;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        blend(image, x.floor(), y.floor(), rgb, alpha);
    }
}

/// Text centred on `p`.
fn text_at(image: &mut Image, p: (f64, f64), s: &str) {
    let x0 = (p.0 - font::text_width(s) as f64 / 2.0).round();
    let y0 = (p.1 - font::HEIGHT as f64 / 2.0).round();
    for (n, c) in s.chars().enumerate() {
        for (r, bits) in font::glyph_or_fallback(c).iter().enumerate() {
            for col in 0..font::WIDTH {
                if bits >> (font::WIDTH - 1 - col) & 1 == 1 {
                    let x = x0 + (n * font::ADVANCE + col) as f64;
                    blend(image, x, y0 + r as f64, TEXT, 1.0);
                }
            }
        }
    }
}

fn blend(image: &mut Image, x: f64, y: f64, rgb: [u8; 3], alpha: f32) {
    if !(x >= 0.0 && y >= 0.0 && x < image.width as f64 && y < image.height as f64) {
        return;
    }
    let i = 3 * (y as usize * image.width + x as usize);
    for k in 0..3 {
        let old = image.rgb[i + k] as f32;
        image.rgb[i + k] = (old + (rgb[k] as f32 - old) * alpha).round() as u8;
    }
}
