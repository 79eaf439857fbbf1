//! Survey geometry from the trace headers: the inline × crossline grid, its sorting, missing and
//! duplicate traces, offsets, the sample axis, and the world affine.
//!
//! Inline and crossline numbers are read at configurable bytes (189 and 193 by default). Each
//! axis is the set of numbers seen, on a regular step (the greatest common divisor of their
//! differences), in the direction the file runs. Cells with no trace are missing (a trace mask);
//! two traces in one cell are an error naming both, unless a duplicate policy says which to keep.
//! Files with several offsets per cell are pre-stack: one offset is selected or the file refused.
//! When the inline and crossline words are constant, the CDP number (byte 21) makes a 2D line;
//! when that is constant too, or when asked, the traces are read unstructured (one line of
//! traces). The affine from (inline, crossline) to CDP X/Y is a least-squares fit over up to a few
//! thousand traces spread over the grid, with the coordinate scalar applied.

use std::path::Path;

use super::error::{Result, SegyError};
use super::header::{self, TraceHeader};
use super::reader::SegyFile;

/// What to do when two traces share an (inline, crossline, offset).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DuplicatePolicy {
    #[default]
    Error,
    First,
    Last,
}

/// How to read the geometry.
#[derive(Clone, Debug)]
pub struct GeometryOptions {
    pub iline_byte: usize,
    pub xline_byte: usize,
    pub offset_byte: usize,
    pub duplicates: DuplicatePolicy,
    /// Select the traces of this offset in a pre-stack file.
    pub offset: Option<i32>,
    /// Read the traces as one unstructured line, whatever the headers say.
    pub unstructured: bool,
    /// What the samples measure (the file cannot say).
    pub domain: Domain,
}

impl Default for GeometryOptions {
    fn default() -> Self {
        GeometryOptions {
            iline_byte: header::byte::INLINE_3D,
            xline_byte: header::byte::CROSSLINE_3D,
            offset_byte: header::byte::OFFSET,
            duplicates: DuplicatePolicy::Error,
            offset: None,
            unstructured: false,
            domain: Domain::Time,
        }
    }
}

/// One regular axis of line numbers, in file order (the step is negative for a descending axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LineAxis {
    pub first: i32,
    pub last: i32,
    /// i64: two line numbers may be more than i32::MAX apart.
    pub step: i64,
    pub count: usize,
}

impl LineAxis {
    /// Index of `value` on this axis, if it lies on it.
    pub fn index_of(&self, value: i32) -> Option<usize> {
        let d = value as i64 - self.first as i64;
        let step = self.step as i64;
        if d % step != 0 {
            return None;
        }
        let i = d / step;
        (0..self.count as i64).contains(&i).then_some(i as usize)
    }

    pub fn value(&self, index: usize) -> i32 {
        (self.first as i64 + index as i64 * self.step as i64) as i32
    }

    fn from_values(values: &[i32], first_in_file: i32, last_in_file: i32) -> LineAxis {
        let min = *values.iter().min().expect("at least one trace");
        let max = *values.iter().max().expect("at least one trace");
        let step = values
            .iter()
            .fold(0u64, |g, &v| gcd(g, (v as i64 - min as i64).unsigned_abs()));
        let step = step.max(1) as i64;
        let count = ((max as i64 - min as i64) / step + 1) as usize;
        if first_in_file > last_in_file {
            LineAxis {
                first: max,
                last: min,
                step: -step,
                count,
            }
        } else {
            LineAxis {
                first: min,
                last: max,
                step,
                count,
            }
        }
    }
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// The order of traces in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sorting {
    /// Each inline is contiguous (crossline numbers vary fastest).
    Inline,
    /// Each crossline is contiguous.
    Crossline,
    /// Neither: traces are found through the index.
    Unsorted,
    /// No grid: traces in file order.
    Unstructured,
}

/// What kind of survey the headers describe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SurveyKind {
    #[serde(rename = "3d")]
    Volume3d,
    #[serde(rename = "2d")]
    Line2d,
    #[serde(rename = "unstructured")]
    Unstructured,
}

/// What the vertical axis measures. SEG-Y does not say: a depth survey's files keep the
/// sample interval field in the vertical unit × 1000 (mm for metres), as time's holds µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    /// Two-way time, ms.
    #[default]
    Time,
    /// Depth, metres.
    Depth,
}

impl Domain {
    pub fn is_time(&self) -> bool {
        *self == Domain::Time
    }
}

/// The vertical axis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SampleAxis {
    pub count: usize,
    /// Sample interval in microseconds (or the file's vertical unit × 1000).
    pub interval_us: f64,
    /// The first sample's position in ms, or metres in depth (the delay recording time,
    /// scaled).
    pub start: f64,
    /// Time or depth (written only for depth: a store without it is in time).
    #[serde(default, skip_serializing_if = "Domain::is_time")]
    pub domain: Domain,
}

/// World coordinates of (inline, crossline):
/// `origin + (il - il0)·per_inline + (xl - xl0)·per_crossline`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Affine {
    pub inline0: i32,
    pub crossline0: i32,
    pub origin: [f64; 2],
    pub per_inline: [f64; 2],
    pub per_crossline: [f64; 2],
    /// Largest distance between a fitted and a header position among the traces fitted.
    pub max_residual: f64,
}

impl Affine {
    pub fn world(&self, inline: f64, crossline: f64) -> [f64; 2] {
        let di = inline - self.inline0 as f64;
        let dj = crossline - self.crossline0 as f64;
        [
            self.origin[0] + di * self.per_inline[0] + dj * self.per_crossline[0],
            self.origin[1] + di * self.per_inline[1] + dj * self.per_crossline[1],
        ]
    }
}

use super::trace_index::{AffineIndex, TraceIndex, NO_TRACE};

/// The geometry of a survey file.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub kind: SurveyKind,
    pub inlines: LineAxis,
    pub crosslines: LineAxis,
    pub sorting: Sorting,
    /// Distinct offsets in the file, in order of first appearance.
    pub offsets: Vec<i32>,
    /// The offset selected in a pre-stack file.
    pub selected_offset: Option<i32>,
    pub samples: SampleAxis,
    /// Traces in the grid.
    pub traces: u64,
    /// Grid cells with no trace.
    pub missing: u64,
    /// Traces dropped by the duplicate policy.
    pub duplicates: u64,
    pub affine: Option<Affine>,
    /// Trace number of each cell.
    index: TraceIndex,
}

/// A full, regular survey's geometry as a plan of tasks records it: every field, and the
/// affine rule of its trace table in place of the table.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeometryRecord {
    pub kind: SurveyKind,
    pub inlines: LineAxis,
    pub crosslines: LineAxis,
    pub sorting: Sorting,
    pub offsets: Vec<i32>,
    pub selected_offset: Option<i32>,
    pub samples: SampleAxis,
    pub traces: u64,
    pub missing: u64,
    pub duplicates: u64,
    pub affine: Option<Affine>,
    pub trace_rule: AffineIndex,
}

impl Geometry {
    /// The trace at grid cell (inline index, crossline index).
    pub fn trace_at(&self, il: usize, xl: usize) -> Option<u64> {
        self.index.get(il, xl, self.crosslines.count)
    }

    /// The geometry in a few numbers, when every cell holds a trace and the table follows an
    /// affine rule (`None` otherwise: a task must infer it from the headers).
    pub fn record(&self) -> Option<GeometryRecord> {
        let trace_rule = self
            .index
            .affine(self.inlines.count, self.crosslines.count)?;
        Some(GeometryRecord {
            kind: self.kind,
            inlines: self.inlines,
            crosslines: self.crosslines,
            sorting: self.sorting,
            offsets: self.offsets.clone(),
            selected_offset: self.selected_offset,
            samples: self.samples,
            traces: self.traces,
            missing: self.missing,
            duplicates: self.duplicates,
            affine: self.affine,
            trace_rule,
        })
    }

    /// The geometry a record describes.
    pub fn from_record(r: &GeometryRecord) -> Geometry {
        Geometry {
            kind: r.kind,
            inlines: r.inlines,
            crosslines: r.crosslines,
            sorting: r.sorting,
            offsets: r.offsets.clone(),
            selected_offset: r.selected_offset,
            samples: r.samples,
            traces: r.traces,
            missing: r.missing,
            duplicates: r.duplicates,
            affine: r.affine,
            index: TraceIndex::Affine {
                rule: r.trace_rule,
                inlines: r.inlines.count,
                crosslines: r.crosslines.count,
            },
        }
    }

    /// Cells in the grid.
    pub fn cells(&self) -> usize {
        self.inlines.count * self.crosslines.count
    }

    /// Whether each cell, inline-major, holds a trace.
    pub fn trace_mask(&self) -> impl Iterator<Item = bool> + '_ {
        (0..self.cells()).map(|c| self.index.has(c))
    }

    /// World coordinates of the four corner cells: (inline, crossline, x, y).
    pub fn corners(&self) -> Option<[(i32, i32, f64, f64); 4]> {
        let a = self.affine?;
        let c = |il: i32, xl: i32| {
            let [x, y] = a.world(il as f64, xl as f64);
            (il, xl, x, y)
        };
        let (i0, i1, j0, j1) = (
            self.inlines.first,
            self.inlines.last,
            self.crosslines.first,
            self.crosslines.last,
        );
        Some([c(i0, j0), c(i0, j1), c(i1, j0), c(i1, j1)])
    }
}

impl GeometryOptions {
    /// Checks that the header bytes lie in the trace header.
    pub fn validate(&self, path: &Path) -> Result<()> {
        for (name, byte) in [
            ("--iline-byte", self.iline_byte),
            ("--xline-byte", self.xline_byte),
            ("--offset-byte", self.offset_byte),
        ] {
            if !(1..=header::TRACE_HEADER_SIZE - 3).contains(&byte) {
                return Err(SegyError::Option {
                    path: path.to_path_buf(),
                    problem: format!(
                        "{name} {byte} is outside the trace header (1 to 237 for a 4-byte word)"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The words of one trace header that geometry needs (options validated).
    pub fn key(&self, h: &TraceHeader<'_>) -> TraceKey {
        TraceKey {
            il: h.word(self.iline_byte),
            xl: h.word(self.xline_byte),
            off: h.word(self.offset_byte),
            cdp: h.word(header::byte::CDP),
        }
    }
}

/// The header words geometry is inferred from, for one trace.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceKey {
    pub il: i32,
    pub xl: i32,
    pub off: i32,
    pub cdp: i32,
}

/// Reads the geometry of `file` (one pass over its trace headers).
pub fn infer_geometry(file: &SegyFile, options: &GeometryOptions) -> Result<Geometry> {
    options.validate(file.path())?;
    let keys = if options.unstructured {
        Vec::new()
    } else {
        file.map_headers(0..file.traces(), |_, h| options.key(&h))?
    };
    geometry_from_keys(file, &keys, options)
}

/// The geometry of `file` from its trace keys (one per trace, in file order), for callers that
/// read the headers in a pass of their own.
pub fn geometry_from_keys(
    file: &SegyFile,
    keys: &[TraceKey],
    options: &GeometryOptions,
) -> Result<Geometry> {
    let path = file.path();
    options.validate(path)?;
    let n = file.traces();
    let samples = sample_axis(file, options.domain)?;
    if options.unstructured {
        return Ok(unstructured(n, samples));
    }
    if keys.len() as u64 != n {
        return Err(SegyError::geometry(
            path,
            format!("{} trace keys for {n} traces", keys.len()),
        ));
    }
    let offsets = distinct_in_order(keys.iter().map(|k| k.off));
    let selected: Vec<(u64, TraceKey)> = match options.offset {
        Some(o) => {
            if !offsets.contains(&o) {
                return Err(SegyError::Option {
                    path: path.to_path_buf(),
                    problem: format!(
                        "no trace has offset {o} (bytes {}-{}); the file's offsets are {}",
                        options.offset_byte,
                        options.offset_byte + 3,
                        list(&offsets)
                    ),
                });
            }
            keys.iter()
                .enumerate()
                .filter(|(_, k)| k.off == o)
                .map(|(t, k)| (t as u64, *k))
                .collect()
        }
        None => keys
            .iter()
            .enumerate()
            .map(|(t, k)| (t as u64, *k))
            .collect(),
    };
    let constant = |sel: &[(u64, TraceKey)], f: fn(&TraceKey) -> i32| {
        sel.iter().all(|(_, k)| f(k) == f(&sel[0].1))
    };
    let mut kind = SurveyKind::Volume3d;
    let mut selected = selected;
    if selected.len() > 1 && constant(&selected, |k| k.il) && constant(&selected, |k| k.xl) {
        // No inline/crossline numbers: a 2D line numbered by CDP, or no geometry at all.
        for (_, k) in selected.iter_mut() {
            k.xl = k.cdp;
        }
        if constant(&selected, |k| k.xl) {
            return Ok(unstructured(n, samples));
        }
        kind = SurveyKind::Line2d;
    }
    let ils: Vec<i32> = selected.iter().map(|(_, k)| k.il).collect();
    let xls: Vec<i32> = selected.iter().map(|(_, k)| k.xl).collect();
    let (first, last) = (selected[0].1, selected[selected.len() - 1].1);
    let inlines = LineAxis::from_values(&ils, first.il, last.il);
    let crosslines = LineAxis::from_values(&xls, first.xl, last.xl);
    let cells = inlines.count as u128 * crosslines.count as u128;
    let allowed = (selected.len() as u128 * 64).max(1 << 16);
    if cells > allowed {
        return Err(SegyError::geometry(
            path,
            format!(
                "inline numbers (bytes {}-{}) {}..{} step {} and crossline numbers (bytes {}-{}) {}..{} step {} span {} cells for {} traces: wrong header bytes? set --iline-byte/--xline-byte, or read with --unstructured",
                options.iline_byte, options.iline_byte + 3, inlines.first, inlines.last, inlines.step,
                options.xline_byte, options.xline_byte + 3, crosslines.first, crosslines.last, crosslines.step,
                cells, selected.len()
            ),
        ));
    }
    let mut index = vec![NO_TRACE; cells as usize];
    let mut duplicates = 0u64;
    for &(t, k) in &selected {
        let (Some(i), Some(j)) = (inlines.index_of(k.il), crosslines.index_of(k.xl)) else {
            return Err(SegyError::geometry(
                path,
                format!(
                    "trace {t}: inline {} / crossline {} is off the inferred grid",
                    k.il, k.xl
                ),
            ));
        };
        let cell = i * crosslines.count + j;
        let previous = index[cell];
        if previous == NO_TRACE {
            index[cell] = t;
            continue;
        }
        if options.offset.is_none() && offsets.len() > 1 && keys[previous as usize].off != k.off {
            return Err(SegyError::geometry(
                path,
                format!(
                    "pre-stack file: {} offsets (bytes {}-{}: {}) share inline/crossline positions (traces {previous} and {t} are both at inline {}, crossline {}); select one with --offset VALUE, or read every trace with --unstructured",
                    offsets.len(), options.offset_byte, options.offset_byte + 3, list(&offsets), k.il, k.xl
                ),
            ));
        }
        duplicates += 1;
        match options.duplicates {
            DuplicatePolicy::Error => {
                return Err(SegyError::geometry(
                    path,
                    format!(
                        "duplicate traces: traces {previous} and {t} are both at inline {}, crossline {} (bytes {}, {}); keep one with --duplicates first|last",
                        k.il, k.xl, options.iline_byte, options.xline_byte
                    ),
                ))
            }
            DuplicatePolicy::First => {}
            DuplicatePolicy::Last => index[cell] = t,
        }
    }
    let traces = selected.len() as u64 - duplicates;
    let sorting = sorting(&selected, &inlines, &crosslines);
    let mut geometry = Geometry {
        kind,
        inlines,
        crosslines,
        sorting,
        offsets,
        selected_offset: options.offset,
        samples,
        traces,
        missing: cells as u64 - traces,
        duplicates,
        affine: None,
        index: TraceIndex::Listed(index),
    };
    geometry.affine = fit_affine(file, &geometry)?;
    Ok(geometry)
}

/// The distinct values in order of first appearance. A value equal to the one before it is seen
/// already, which spares the hash set most lookups (keys come in runs: an inline's traces, one
/// offset per file).
fn distinct_in_order(values: impl Iterator<Item = i32>) -> Vec<i32> {
    let mut seen = std::collections::HashSet::new();
    let mut last = None;
    values
        .filter(|&v| last.replace(v) != Some(v) && seen.insert(v))
        .collect()
}

fn list(values: &[i32]) -> String {
    let shown: Vec<String> = values.iter().take(8).map(|v| v.to_string()).collect();
    let more = if values.len() > 8 {
        format!(", … ({} in all)", values.len())
    } else {
        String::new()
    };
    format!("{}{more}", shown.join(", "))
}

fn unstructured(traces: u64, samples: SampleAxis) -> Geometry {
    let count = traces as usize;
    Geometry {
        kind: SurveyKind::Unstructured,
        inlines: LineAxis {
            first: 1,
            last: 1,
            step: 1,
            count: 1,
        },
        crosslines: LineAxis {
            first: 1,
            last: count as i32,
            step: 1,
            count,
        },
        sorting: Sorting::Unstructured,
        offsets: Vec::new(),
        selected_offset: None,
        samples,
        traces,
        missing: 0,
        duplicates: 0,
        affine: None,
        index: TraceIndex::Listed((0..traces).collect()),
    }
}

/// Inline-sorted when every inline is one contiguous run of traces, crossline-sorted when every
/// crossline is; a single trace or a single line of one trace per line counts as crossline-sorted,
/// as segyio reports it.
fn sorting(selected: &[(u64, TraceKey)], inlines: &LineAxis, crosslines: &LineAxis) -> Sorting {
    let runs = |f: fn(&TraceKey) -> i32| {
        1 + selected
            .windows(2)
            .filter(|w| f(&w[0].1) != f(&w[1].1))
            .count()
    };
    let il_contiguous =
        runs(|k| k.il) == distinct_in_order(selected.iter().map(|(_, k)| k.il)).len();
    let xl_contiguous =
        runs(|k| k.xl) == distinct_in_order(selected.iter().map(|(_, k)| k.xl)).len();
    match (il_contiguous, xl_contiguous) {
        (true, true) if inlines.count == 1 && crosslines.count > 1 => Sorting::Inline,
        (true, true) => Sorting::Crossline,
        (true, false) => Sorting::Inline,
        (false, true) => Sorting::Crossline,
        (false, false) => Sorting::Unsorted,
    }
}

/// The sample axis by segyio's rule: the interval is the binary header's (3217) or the first
/// trace's (117), whichever is positive; when both are and they disagree, neither is trusted
/// and 4000 µs is assumed, as when both are zero (then a rev 2 64-bit interval at 3273 is used
/// if present). The first sample's time is the first trace's delay (109) with its scalar (215).
fn sample_axis(file: &SegyFile, domain: Domain) -> Result<SampleAxis> {
    let first = file.header_copy(0)?;
    let h = TraceHeader::new(&first, file.layout.endian);
    let binary = file.binary.field(super::binary::byte::INTERVAL, 2) as f64;
    let trace = h.sample_interval() as f64;
    let interval_us = match (binary > 0.0, trace > 0.0) {
        (true, false) => binary,
        (false, true) => trace,
        (true, true) if binary == trace => binary,
        (false, false) if file.binary.interval() > 0.0 => file.binary.interval(),
        _ => FALLBACK_INTERVAL_US,
    };
    Ok(SampleAxis {
        count: file.samples(),
        interval_us,
        start: h.delay_ms(),
        domain,
    })
}

/// The sample interval assumed when the headers give none, or contradict each other.
pub const FALLBACK_INTERVAL_US: f64 = 4000.0;

/// Least-squares fit of CDP X/Y against (inline, crossline) over at most ~4096 traces.
fn fit_affine(file: &SegyFile, g: &Geometry) -> Result<Option<Affine>> {
    let stride_i = g.inlines.count.div_ceil(64).max(1);
    let stride_j = g.crosslines.count.div_ceil(64).max(1);
    let mut cells: Vec<(usize, usize)> = Vec::new();
    let mut rows: Vec<usize> = (0..g.inlines.count).step_by(stride_i).collect();
    rows.push(g.inlines.count - 1);
    let mut cols: Vec<usize> = (0..g.crosslines.count).step_by(stride_j).collect();
    cols.push(g.crosslines.count - 1);
    for &i in &rows {
        for &j in &cols {
            cells.push((i, j));
        }
    }
    cells.dedup();
    let mut points = Vec::new();
    for (i, j) in cells {
        if let Some(t) = g.trace_at(i, j) {
            let bytes = file.header_copy(t)?;
            let h = TraceHeader::new(&bytes, file.layout.endian);
            let (il, xl) = (g.inlines.value(i), g.crosslines.value(j));
            points.push((il as f64, xl as f64, h.cdp_x(), h.cdp_y()));
        }
    }
    if points.is_empty() || points.iter().all(|p| p.2 == 0.0 && p.3 == 0.0) {
        return Ok(None);
    }
    Ok(Some(least_squares(
        &points,
        g.inlines.first,
        g.crosslines.first,
    )))
}

fn least_squares(points: &[(f64, f64, f64, f64)], il0: i32, xl0: i32) -> Affine {
    // Columns: 1, di, dj (only those that vary).
    let vary_i = points.iter().any(|p| p.0 != points[0].0);
    let vary_j = points.iter().any(|p| p.1 != points[0].1);
    let basis = |p: &(f64, f64, f64, f64)| -> Vec<f64> {
        let mut v = vec![1.0];
        if vary_i {
            v.push(p.0 - il0 as f64);
        }
        if vary_j {
            v.push(p.1 - xl0 as f64);
        }
        v
    };
    let m = 1 + vary_i as usize + vary_j as usize;
    let solve = |target: fn(&(f64, f64, f64, f64)) -> f64| -> Vec<f64> {
        let mut a = vec![vec![0.0; m + 1]; m];
        for p in points {
            let b = basis(p);
            for r in 0..m {
                for c in 0..m {
                    a[r][c] += b[r] * b[c];
                }
                a[r][m] += b[r] * target(p);
            }
        }
        gauss(a)
    };
    let sx = solve(|p| p.2);
    let sy = solve(|p| p.3);
    let pick = |s: &Vec<f64>, which: usize| -> f64 {
        // which: 1 = inline column, 2 = crossline column
        let mut k = 1;
        if vary_i {
            if which == 1 {
                return s[k];
            }
            k += 1;
        }
        if vary_j && which == 2 {
            return s[k];
        }
        0.0
    };
    let mut affine = Affine {
        inline0: il0,
        crossline0: xl0,
        origin: [sx[0], sy[0]],
        per_inline: [pick(&sx, 1), pick(&sy, 1)],
        per_crossline: [pick(&sx, 2), pick(&sy, 2)],
        max_residual: 0.0,
    };
    affine.max_residual = points
        .iter()
        .map(|p| {
            let [x, y] = affine.world(p.0, p.1);
            ((x - p.2).powi(2) + (y - p.3).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    affine
}

/// Solves a small augmented system by Gaussian elimination with partial pivoting.
fn gauss(mut a: Vec<Vec<f64>>) -> Vec<f64> {
    let m = a.len();
    for col in 0..m {
        let pivot = (col..m)
            .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        let p = a[col][col];
        if p.abs() < 1e-300 {
            continue;
        }
        for r in 0..m {
            if r != col {
                let f = a[r][col] / p;
                for c in col..=m {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    (0..m)
        .map(|r| {
            if a[r][r].abs() < 1e-300 {
                0.0
            } else {
                a[r][m] / a[r][r]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_in_file_order_with_gcd_step() {
        let a = LineAxis::from_values(&[10, 14, 22, 18], 10, 22);
        assert_eq!(
            a,
            LineAxis {
                first: 10,
                last: 22,
                step: 4,
                count: 4
            }
        );
        let d = LineAxis::from_values(&[4, 3, 2, 1], 4, 1);
        assert_eq!(
            d,
            LineAxis {
                first: 4,
                last: 1,
                step: -1,
                count: 4
            }
        );
        assert_eq!(d.index_of(2), Some(2));
        assert_eq!(a.index_of(12), None);
    }

    #[test]
    fn least_squares_recovers_a_rotated_grid() {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let mut pts = Vec::new();
        for il in 100..105 {
            for xl in 200..210 {
                let (di, dj) = ((il - 100) as f64 * 25.0, (xl - 200) as f64 * 12.5);
                pts.push((
                    il as f64,
                    xl as f64,
                    5e5 + c * di - s * dj,
                    6e6 + s * di + c * dj,
                ));
            }
        }
        let a = least_squares(&pts, 100, 200);
        assert!(a.max_residual < 1e-6, "{a:?}");
        assert!((a.per_inline[0] - 25.0 * c).abs() < 1e-9);
    }
}
