//! SEG-Y: reading (memory-mapped, parallel, every standard sample format in both byte orders),
//! geometry inference, and writing.
//!
//! The reader aims at segyio parity: the same decoded samples bit for bit (IBM floats included),
//! the same header values and the same geometry on every file segyio opens, and a correct reading
//! or a clear error on the files it does not (rev 2 extended headers, variable-count extended
//! textual headers, formats 4, 7 and 15).
//!
//! - [`format`](mod@format): sample formats and byte order.
//! - [`text`], [`binary`], [`header`]: the textual, binary and trace headers.
//! - [`reader`]: opening a file, its trace layout, parallel trace access.
//! - [`geometry`]: the inline × crossline grid and the world affine.
//! - [`writer`]: writing files trace by trace.

pub mod binary;
pub mod error;
pub mod format;
pub mod geometry;
pub mod header;
pub mod ibm;
pub mod reader;
pub mod report;
pub mod text;
pub mod trace_index;
pub mod writer;

pub use error::SegyError;
pub use format::{Endian, SampleFormat};
pub use geometry::{
    infer_geometry, Domain, DuplicatePolicy, Geometry, GeometryOptions, GeometryRecord, LineAxis,
    Sorting, SurveyKind,
};
pub use header::{byte as trace_header_byte, TRACE_HEADER_SIZE};
pub use reader::{ReadOptions, SegyFile, TraceLayout};
pub use text::TextEncoding;
pub use writer::{SegyWriter, TraceHeaderBuilder, WriterSpec};

/// Bytes as lowercase hexadecimal (headers kept in a store's attributes).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of [`hex`]'s text, or `None` where it is not hexadecimal.
pub fn unhex(text: &str) -> Option<Vec<u8>> {
    if text.len() % 2 != 0 {
        return None;
    }
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(text.get(i..i + 2)?, 16).ok())
        .collect()
}
