//! The spectrum as a PNG a person can read: the histogram (log10(1 + count) through viridis,
//! empty bins dark), amplitude along x with rounded ticks in amplitude units, occlusion along y,
//! a colour bar with log-count ticks, and a title with the store, level, voxel count and the
//! occlusion's parameters. Text is the `font` module at twice its size. The image is
//! always [`WIDTH`] × [`HEIGHT`]; with more bins than the plot has pixels, a pixel shows the
//! largest count of the bins it covers (so that isolated bins stay visible and an even spectrum
//! stays even).

use std::path::Path;

use serde_json::Value;

use super::bins::Spectrum;
use super::error::SpectrumError;
use crate::store::names;
use crate::util::colormap::viridis;
use crate::util::font;
use crate::util::png::write_rgb;
use crate::util::ticks::{format_count, format_g, format_tick, nice_ticks, with_separators};

pub const WIDTH: u32 = 860;
pub const HEIGHT: u32 = 760;

/// Font scale, plot origin (top left) and size in pixels.
const S: usize = 2;
const LINE: usize = 24;
const PLOT_X: usize = 120;
const PLOT_Y: usize = 118;
const PLOT: usize = 560;
const BAR_X: usize = PLOT_X + PLOT + 40;
const BAR_W: usize = 26;

const PAPER: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [30, 30, 30];
const FRAME: [u8; 3] = [110, 110, 110];
const EMPTY: [u8; 3] = [16, 16, 22];

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Canvas {
        Canvas {
            w,
            h,
            px: PAPER.repeat(w * h),
        }
    }

    fn fill(&mut self, x0: usize, y0: usize, x1: usize, y1: usize, rgb: [u8; 3]) {
        for y in y0..y1.min(self.h) {
            for x in x0..x1.min(self.w) {
                let i = 3 * (y * self.w + x);
                self.px[i..i + 3].copy_from_slice(&rgb);
            }
        }
    }

    /// Text with its top left at (x, y).
    fn text(&mut self, x: usize, y: usize, s: &str, rgb: [u8; 3]) {
        for (n, c) in s.chars().enumerate() {
            let rows = font::glyph_or_fallback(c);
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..font::WIDTH {
                    if bits >> (font::WIDTH - 1 - col) & 1 == 1 {
                        let gx = x + (n * font::ADVANCE + col) * S;
                        self.fill(gx, y + r * S, gx + S, y + (r + 1) * S, rgb);
                    }
                }
            }
        }
    }

    /// Text running upwards (turned a quarter left) from `bottom`, its glyphs' tops at `x`.
    fn text_up(&mut self, x: usize, bottom: usize, s: &str, rgb: [u8; 3]) {
        for (n, c) in s.chars().enumerate() {
            let rows = font::glyph_or_fallback(c);
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..font::WIDTH {
                    if bits >> (font::WIDTH - 1 - col) & 1 == 1 {
                        let u = (n * font::ADVANCE + col + 1) * S;
                        let Some(y) = bottom.checked_sub(u) else {
                            continue;
                        };
                        self.fill(x + r * S, y, x + (r + 1) * S, y + S, rgb);
                    }
                }
            }
        }
    }
}

fn width(s: &str) -> usize {
    font::text_width(s) * S
}

/// A parameter compactly: strings bare, null entries left out, `{"kind": k}` as k, other
/// objects as `(key=value,…)`.
fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(value_text).collect::<Vec<_>>().join(",")
        ),
        Value::Object(o) => {
            let entries: Vec<(&String, &Value)> = o.iter().filter(|(_, v)| !v.is_null()).collect();
            match entries.as_slice() {
                [(k, v)] if k.as_str() == "kind" => value_text(v),
                _ => format!(
                    "({})",
                    entries
                        .iter()
                        .map(|(k, v)| format!("{k}={}", value_text(v)))
                        .collect::<Vec<_>>()
                        .join(",")
                ),
            }
        }
        other => other.to_string(),
    }
}

/// Fits `items` (joined by two spaces) into at most `lines` lines of `chars` characters.
fn wrap(items: &[String], chars: usize, lines: usize) -> Vec<String> {
    let mut out: Vec<String> = vec![String::new()];
    for item in items {
        let full = out.len() >= lines;
        let cur = out.last_mut().expect("non-empty");
        let extra = if cur.is_empty() { 0 } else { 2 };
        if cur.chars().count() + extra + item.chars().count() <= chars {
            if extra > 0 {
                cur.push_str("  ");
            }
            cur.push_str(item);
        } else if !full {
            out.push(item.clone());
        } else {
            cur.push_str("  ...");
            break;
        }
    }
    out.into_iter().map(|l| truncate(&l, chars)).collect()
}

fn truncate(s: &str, chars: usize) -> String {
    if s.chars().count() <= chars {
        return s.to_string();
    }
    let mut t: String = s.chars().take(chars.saturating_sub(3)).collect();
    t.push_str("...");
    t
}

/// The title and subtitle lines.
fn headings(sp: &Spectrum, chars: usize) -> Vec<String> {
    let store = Path::new(&sp.store)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| sp.store.clone());
    // The store's name gives way first when the line is too long.
    let rest = format!(
        ": occlusion spectrum, level {}, {} voxels",
        sp.level,
        with_separators(sp.voxels)
    );
    let room = chars.saturating_sub(rest.chars().count()).max(8);
    let store = if store.chars().count() > room {
        let tail: Vec<char> = store.chars().rev().take(room - 3).collect();
        format!("...{}", tail.into_iter().rev().collect::<String>())
    } else {
        store
    };
    let title = format!("{store}{rest}");
    let mut items = vec![format!("bins {0}x{0}", sp.bins)];
    if sp.name != names::OCCLUSION {
        items.push(format!("volume={}", sp.name));
    }
    for key in ["mapping", "mask", "radius", "boundary", "algorithm"] {
        if let Some(v) = sp.parameters.get(key) {
            items.push(format!("{key}={}", value_text(v)));
        }
    }
    if let Some(r) = sp.region {
        items.push(format!(
            "region {}..{},{}..{},{}..{} (voxels)",
            r.lo[0], r.hi[0], r.lo[1], r.hi[1], r.lo[2], r.hi[2]
        ));
    }
    let mut out = vec![truncate(&title, chars)];
    out.extend(wrap(&items, chars, 3));
    out
}

/// Draws `spectrum` and writes it to `path` as an RGB PNG (whole or not at all).
pub fn render_png(spectrum: &Spectrum, path: &Path) -> Result<(), SpectrumError> {
    let canvas = draw(spectrum);
    Ok(write_rgb(path, canvas.w, canvas.h, &canvas.px)?)
}

/// The largest count of the bins under each plot pixel, rows from the top (occlusion 1) down.
fn plot_values(sp: &Spectrum) -> Vec<u64> {
    let n = sp.bins;
    let span = |p: usize| {
        let a = p * n / PLOT;
        (a, ((p + 1) * n / PLOT).max(a + 1))
    };
    let mut out = vec![0u64; PLOT * PLOT];
    for py in 0..PLOT {
        let (j0, j1) = span(PLOT - 1 - py);
        for px in 0..PLOT {
            let (i0, i1) = span(px);
            out[py * PLOT + px] = (j0..j1)
                .flat_map(|j| sp.counts[j * n + i0..j * n + i1].iter().copied())
                .max()
                .unwrap_or(0);
        }
    }
    out
}

fn draw(sp: &Spectrum) -> Canvas {
    let mut c = Canvas::new(WIDTH as usize, HEIGHT as usize);
    let chars = (WIDTH as usize - 28) / (font::ADVANCE * S);
    for (n, line) in headings(sp, chars).iter().enumerate() {
        c.text(14, 14 + n * LINE, line, INK);
    }
    // The histogram.
    let values = plot_values(sp);
    let max = values.iter().copied().max().unwrap_or(0);
    let scale = (1.0 + max as f64).log10();
    let t_of = |v: u64| (1.0 + v as f64).log10() / scale;
    for py in 0..PLOT {
        for px in 0..PLOT {
            let v = values[py * PLOT + px];
            let rgb = if v == 0 { EMPTY } else { viridis(t_of(v)) };
            c.fill(
                PLOT_X + px,
                PLOT_Y + py,
                PLOT_X + px + 1,
                PLOT_Y + py + 1,
                rgb,
            );
        }
    }
    let (x0, y0, x1, y1) = (PLOT_X - 1, PLOT_Y - 1, PLOT_X + PLOT, PLOT_Y + PLOT);
    c.fill(x0, y0, x1 + 1, y0 + 1, FRAME);
    c.fill(x0, y1, x1 + 1, y1 + 1, FRAME);
    c.fill(x0, y0, x0 + 1, y1 + 1, FRAME);
    c.fill(x1, y0, x1 + 1, y1 + 1, FRAME);
    if max == 0 {
        let msg = "no voxels counted";
        c.text(
            PLOT_X + (PLOT - width(msg)) / 2,
            PLOT_Y + PLOT / 2 - 9,
            msg,
            [200, 200, 200],
        );
    }
    // y axis: occlusion.
    for k in 0..=4 {
        let label = ["0", "0.25", "0.5", "0.75", "1"][k];
        let y = PLOT_Y + PLOT - (k * PLOT / 4).min(PLOT - 1) - 1;
        c.fill(PLOT_X - 8, y, PLOT_X - 1, y + 1, INK);
        let ty = (y + 1).saturating_sub(7 * S / 2 + 1);
        c.text(PLOT_X - 12 - width(label), ty, label, INK);
    }
    let title = "occlusion";
    c.text_up(24, PLOT_Y + (PLOT + width(title)) / 2, title, INK);
    // x axis: amplitude.
    let (lo, hi) = sp.range;
    let tick_y = PLOT_Y + PLOT + 1;
    if hi > lo {
        let mut max_ticks = 7;
        let (ticks, step) = loop {
            let (t, step) = nice_ticks(lo, hi, max_ticks);
            let widest = t
                .iter()
                .map(|&v| width(&format_tick(v, step)))
                .max()
                .unwrap_or(0);
            let spacing = step / (hi - lo) * PLOT as f64;
            if widest as f64 + 14.0 <= spacing || max_ticks <= 2 {
                break (t, step);
            }
            max_ticks -= 1;
        };
        for v in ticks {
            let x = PLOT_X
                + (((v - lo) / (hi - lo)) * PLOT as f64)
                    .round()
                    .min(PLOT as f64 - 1.0) as usize;
            c.fill(x, tick_y, x + 1, tick_y + 7, INK);
            let label = format_tick(v, step);
            c.text(
                x + 1 - (width(&label) / 2).min(x + 1),
                tick_y + 11,
                &label,
                INK,
            );
        }
    } else {
        let left = format!("< {}", lo);
        let right = format!(">= {}", lo);
        c.fill(PLOT_X, tick_y, PLOT_X + 1, tick_y + 7, INK);
        c.fill(PLOT_X + PLOT - 1, tick_y, PLOT_X + PLOT, tick_y + 7, INK);
        c.text(PLOT_X, tick_y + 11, &left, INK);
        c.text(PLOT_X + PLOT - width(&right), tick_y + 11, &right, INK);
    }
    let title = if hi > lo {
        format!(
            "amplitude  (intensity 0..1 over {}..{})",
            format_g(lo),
            format_g(hi)
        )
    } else {
        format!("amplitude  (intensity a step at {})", format_g(lo))
    };
    let title = truncate(&title, PLOT * 3 / 2 / (font::ADVANCE * S));
    let tx = (PLOT_X + PLOT / 2)
        .saturating_sub(width(&title) / 2)
        .max(PLOT_X - 60);
    c.text(tx, tick_y + 11 + LINE + 4, &title, INK);
    // The colour bar.
    for y in 0..PLOT {
        let rgb = viridis(1.0 - y as f64 / (PLOT - 1) as f64);
        c.fill(BAR_X, PLOT_Y + y, BAR_X + BAR_W, PLOT_Y + y + 1, rgb);
    }
    let bar_tick = |c: &mut Canvas, y: usize, label: &str| {
        c.fill(BAR_X + BAR_W, y, BAR_X + BAR_W + 6, y + 1, INK);
        c.text(BAR_X + BAR_W + 10, (y + 1).saturating_sub(8), label, INK);
    };
    let y_of = |v: u64| PLOT_Y + PLOT - 1 - (t_of(v) * (PLOT - 1) as f64).round() as usize;
    if max > 0 {
        // Powers of ten, then the largest count where it does not crowd the last of them.
        let (mut p, mut last) = (1u64, (1u64, y_of(1)));
        while p <= max {
            last = (p, y_of(p));
            bar_tick(&mut c, last.1, &format_count(p));
            match p.checked_mul(10) {
                Some(q) => p = q,
                None => break,
            }
        }
        if last.0 != max && last.1.saturating_sub(y_of(max)) >= 24 {
            bar_tick(&mut c, y_of(max), &format_count(max));
        }
    }
    // Empty bins: the swatch under the bar.
    let sy = PLOT_Y + PLOT + 12;
    c.fill(BAR_X, sy, BAR_X + BAR_W, sy + 16, EMPTY);
    c.text(BAR_X + BAR_W + 10, sy, "0", INK);
    let bar_title = "voxels per bin (log scale)";
    c.text_up(
        BAR_X + BAR_W + 72,
        PLOT_Y + (PLOT + width(bar_title)) / 2,
        bar_title,
        INK,
    );
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_font_covers_every_character_printed() {
        let mut printed = String::from("0123456789.-+e,x:=()<>_/% ");
        printed.push_str("occlusion spectrum of level voxels bins volume mapping mask radius");
        printed.push_str("boundary algorithm region amplitude intensity over a step at");
        printed.push_str("no voxels counted per pixel bin (log scale) ...{}[]");
        for c in printed.chars() {
            assert!(font::glyph(c).is_some(), "no glyph for {c:?}");
        }
    }

    #[test]
    fn parameters_print_compactly() {
        let mask = serde_json::json!({"shape": {"kind": "box"}, "radii": [3, 3, 3], "sigma": null});
        // Keys in the stored order (serde_json's preserve_order) or sorted.
        let text = value_text(&mask);
        assert!(
            text == "(shape=box,radii=[3,3,3])" || text == "(radii=[3,3,3],shape=box)",
            "{text}"
        );
        assert_eq!(value_text(&serde_json::json!("linear")), "linear");
        assert_eq!(value_text(&serde_json::json!(2.5)), "2.5");
    }

    #[test]
    fn wraps_items_into_two_lines() {
        let items: Vec<String> = (0..10).map(|i| format!("item{i}=value")).collect();
        let lines = wrap(&items, 40, 2);
        assert_eq!(lines.len(), 2);
        assert!(lines.iter().all(|l| l.chars().count() <= 40));
        assert!(lines[1].ends_with("..."));
    }
}
