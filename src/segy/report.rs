//! The survey report behind `seisocc info`: headers, layout, geometry, corners and statistics.
//!
//! One [`InfoReport`] serialises to the `--json` object (its top-level keys are a documented
//! interface: `format`, `byte_order`, `traces`, `missing_traces`, `sorting`, `inlines`,
//! `crosslines`, `samples`, `stats`, …) and renders as the human report.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::segy::geometry::{Affine, SampleAxis};
use crate::segy::{
    infer_geometry, GeometryOptions, LineAxis, ReadOptions, SegyError, SegyFile, Sorting,
    SurveyKind,
};
use crate::util::stats::{AmplitudeStats, StatsAccumulator, DEFAULT_PERCENTILES};

/// What `info` reads.
#[derive(Clone, Debug, Default)]
pub struct InfoOptions {
    pub read: ReadOptions,
    pub geometry: GeometryOptions,
}

/// A corner of the survey in world coordinates.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Corner {
    pub inline: i32,
    pub crossline: i32,
    pub x: f64,
    pub y: f64,
}

/// Everything `info` reports.
#[derive(Clone, Debug, Serialize)]
pub struct InfoReport {
    pub path: String,
    pub file_bytes: u64,
    /// Sample format code.
    pub format: u16,
    pub format_name: &'static str,
    pub byte_order: &'static str,
    pub revision: String,
    pub fixed_length_traces: bool,
    pub text_encoding: crate::segy::text::TextEncoding,
    pub textual_header: Vec<String>,
    pub extended_textual_headers: usize,
    pub additional_trace_headers: u32,
    pub binary_header: std::collections::BTreeMap<String, i64>,
    pub traces: u64,
    pub kind: SurveyKind,
    pub sorting: Sorting,
    pub inlines: LineAxis,
    pub crosslines: LineAxis,
    pub offsets: Vec<i32>,
    pub selected_offset: Option<i32>,
    pub missing_traces: u64,
    pub duplicate_traces: u64,
    pub samples: SampleAxis,
    pub affine: Option<Affine>,
    pub corners: Vec<Corner>,
    pub stats: AmplitudeStats,
    pub memory_mapped: bool,
}

/// Opens `path`, infers its geometry and computes statistics over every sample.
/// `progress` is called with the bytes of traces scanned so far (increments).
pub fn survey_info(
    path: &Path,
    options: &InfoOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<InfoReport, SegyError> {
    let file = SegyFile::open(path, &options.read)?;
    let geometry = infer_geometry(&file, &options.geometry)?;
    let parts = file.scan(
        0..file.traces(),
        StatsAccumulator::new,
        |acc, _, _, samples| acc.add(samples),
        progress,
    )?;
    let mut total = StatsAccumulator::new();
    for p in &parts {
        total.merge(p);
    }
    let (major, minor) = file.binary.revision();
    let layout = &file.layout;
    Ok(InfoReport {
        path: path.display().to_string(),
        file_bytes: file.len(),
        format: layout.format.code(),
        format_name: layout.format.description(),
        byte_order: layout.endian.name(),
        revision: format!("{major}.{minor}"),
        fixed_length_traces: file.binary.fixed_length(),
        text_encoding: file.text[0].encoding,
        textual_header: file.text[0].lines(),
        extended_textual_headers: file.text.len() - 1,
        additional_trace_headers: (layout.header_bytes / 240 - 1) as u32,
        binary_header: file
            .binary
            .fields()
            .into_iter()
            .map(|(_, name, v)| (name.to_string(), v))
            .collect(),
        traces: file.traces(),
        kind: geometry.kind,
        sorting: geometry.sorting,
        inlines: geometry.inlines,
        crosslines: geometry.crosslines,
        offsets: geometry.offsets.clone(),
        selected_offset: geometry.selected_offset,
        missing_traces: geometry.missing,
        duplicate_traces: geometry.duplicates,
        samples: geometry.samples,
        affine: geometry.affine,
        corners: geometry
            .corners()
            .map(|cs| {
                cs.iter()
                    .map(|&(inline, crossline, x, y)| Corner {
                        inline,
                        crossline,
                        x,
                        y,
                    })
                    .collect()
            })
            .unwrap_or_default(),
        stats: total.finish(&DEFAULT_PERCENTILES),
        memory_mapped: file.is_mapped(),
    })
}

fn axis(a: &LineAxis) -> String {
    format!(
        "{} .. {} step {} ({} lines)",
        a.first, a.last, a.step, a.count
    )
}

fn opt(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.6e}"))
}

impl InfoReport {
    /// The human-readable report.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{}  ({} bytes)", self.path, self.file_bytes);
        let encoding = match self.text_encoding {
            crate::segy::text::TextEncoding::Ebcdic => "EBCDIC",
            crate::segy::text::TextEncoding::Ascii => "ASCII",
        };
        let _ = writeln!(s, "\nTextual header ({encoding}):");
        let used = self
            .textual_header
            .iter()
            .rposition(|l| !l.trim().is_empty())
            .map_or(0, |i| i + 1);
        for line in &self.textual_header[..used] {
            let _ = writeln!(s, "  {line}");
        }
        let _ = writeln!(s, "\nFile");
        let _ = writeln!(
            s,
            "  format            {} ({}), {}-endian, SEG-Y rev {}",
            self.format, self.format_name, self.byte_order, self.revision
        );
        let _ = writeln!(
            s,
            "  extended headers  {} textual, {} additional per trace",
            self.extended_textual_headers, self.additional_trace_headers
        );
        let _ = writeln!(s, "  traces            {}", self.traces);
        let _ = writeln!(
            s,
            "  samples           {} × {} µs, first at {} ms",
            self.samples.count, self.samples.interval_us, self.samples.start
        );
        let b = &self.binary_header;
        let _ = writeln!(s, "  binary header     interval {} µs, samples {}, format {}, sorting code {}, measurement system {}", b["Interval"], b["Samples"], b["Format"], b["SortingCode"], b["MeasurementSystem"]);
        let kind = match self.kind {
            SurveyKind::Volume3d => "3D",
            SurveyKind::Line2d => "2D line",
            SurveyKind::Unstructured => "unstructured",
        };
        let sorting = match self.sorting {
            Sorting::Inline => ", inline-sorted",
            Sorting::Crossline => ", crossline-sorted",
            Sorting::Unsorted => ", unsorted",
            Sorting::Unstructured => "",
        };
        let _ = writeln!(s, "\nGeometry ({kind}{sorting})");
        let _ = writeln!(s, "  inlines           {}", axis(&self.inlines));
        let _ = writeln!(s, "  crosslines        {}", axis(&self.crosslines));
        if self.offsets.len() > 1 {
            let _ = writeln!(
                s,
                "  offsets           {:?}, selected {:?}",
                self.offsets, self.selected_offset
            );
        }
        let _ = writeln!(s, "  missing traces    {}", self.missing_traces);
        if self.duplicate_traces > 0 {
            let _ = writeln!(s, "  duplicates        {} dropped", self.duplicate_traces);
        }
        for c in &self.corners {
            let _ = writeln!(
                s,
                "  corner            inline {:>6}, crossline {:>6}  ->  x {:.2}, y {:.2}",
                c.inline, c.crossline, c.x, c.y
            );
        }
        if let Some(a) = &self.affine {
            let _ = writeln!(s, "  affine residual   {:.3} (world units)", a.max_residual);
        }
        let st = &self.stats;
        let _ = writeln!(
            s,
            "\nAmplitudes ({} finite samples, {} NaN, {} Inf)",
            st.count, st.nan, st.inf
        );
        let _ = writeln!(
            s,
            "  min {}  max {}  mean {}  rms {}",
            opt(st.min),
            opt(st.max),
            opt(st.mean),
            opt(st.rms)
        );
        let ps: Vec<String> = st
            .percentiles
            .iter()
            .map(|p| format!("p{} {:.6e}", p.percent, p.value))
            .collect();
        let _ = writeln!(s, "  {}", ps.join("  "));
        s
    }
}
