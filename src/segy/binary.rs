//! The 400-byte binary file header: its fields, the sample count and format rules, the byte order.
//!
//! Byte positions are 1-based file offsets as the SEG-Y standard numbers them (3201–3600). The
//! sample count follows segyio's rule (the 16-bit count at 3221, unsigned; the 32-bit rev 2 count
//! at 3269 when the 16-bit one is zero or the revision byte says rev ≥ 2), so both tools agree on
//! every file. The byte order is the rev 2 constant 16909060 at 3297 when present, otherwise
//! whichever order gives a known format code and a plausible sample count.

use super::format::{Endian, SampleFormat};

/// Offset of the binary header in the file.
pub const BINARY_HEADER_OFFSET: u64 = 3200;
/// Size of the binary header.
pub const BINARY_HEADER_SIZE: usize = 400;

/// File byte positions (1-based) of the binary header fields used by name.
pub mod byte {
    pub const INTERVAL: usize = 3217;
    pub const SAMPLES: usize = 3221;
    pub const FORMAT: usize = 3225;
    pub const SORTING_CODE: usize = 3229;
    pub const MEASUREMENT_SYSTEM: usize = 3255;
    pub const EXT_SAMPLES: usize = 3269;
    pub const EXT_INTERVAL: usize = 3273;
    pub const BYTE_ORDER_CONSTANT: usize = 3297;
    pub const REVISION: usize = 3501;
    pub const REVISION_MINOR: usize = 3502;
    pub const FIXED_LENGTH: usize = 3503;
    pub const EXT_TEXT_HEADERS: usize = 3505;
    pub const ADDITIONAL_TRACE_HEADERS: usize = 3507;
    pub const TRAILER_STANZAS: usize = 3529;
}

/// The standard integer fields: (byte, name, size in bytes). Names follow segyio's `BinField`.
pub const BINARY_FIELDS: &[(usize, &str, usize)] = &[
    (3201, "JobID", 4),
    (3205, "LineNumber", 4),
    (3209, "ReelNumber", 4),
    (3213, "Traces", 2),
    (3215, "AuxTraces", 2),
    (3217, "Interval", 2),
    (3219, "IntervalOriginal", 2),
    (3221, "Samples", 2),
    (3223, "SamplesOriginal", 2),
    (3225, "Format", 2),
    (3227, "EnsembleFold", 2),
    (3229, "SortingCode", 2),
    (3231, "VerticalSum", 2),
    (3233, "SweepFrequencyStart", 2),
    (3235, "SweepFrequencyEnd", 2),
    (3237, "SweepLength", 2),
    (3239, "Sweep", 2),
    (3241, "SweepChannel", 2),
    (3243, "SweepTaperStart", 2),
    (3245, "SweepTaperEnd", 2),
    (3247, "Taper", 2),
    (3249, "CorrelatedTraces", 2),
    (3251, "BinaryGainRecovery", 2),
    (3253, "AmplitudeRecovery", 2),
    (3255, "MeasurementSystem", 2),
    (3257, "ImpulseSignalPolarity", 2),
    (3259, "VibratoryPolarity", 2),
    (3261, "ExtTraces", 4),
    (3265, "ExtAuxTraces", 4),
    (3269, "ExtSamples", 4),
    (3289, "ExtSamplesOriginal", 4),
    (3293, "ExtEnsembleFold", 4),
    (3501, "SEGYRevision", 1),
    (3502, "SEGYRevisionMinor", 1),
    (3503, "TraceFlag", 2),
    (3505, "ExtendedHeaders", 2),
];

/// 16-bit fields read unsigned.
const UNSIGNED_FIELDS: [usize; 2] = [byte::SAMPLES, byte::SAMPLES + 2];

/// The binary file header, raw, with the byte order it is read in.
#[derive(Clone, Debug)]
pub struct BinaryHeader {
    raw: [u8; BINARY_HEADER_SIZE],
    endian: Endian,
}

impl BinaryHeader {
    pub fn new(raw: [u8; BINARY_HEADER_SIZE], endian: Endian) -> BinaryHeader {
        BinaryHeader { raw, endian }
    }

    pub fn raw(&self) -> &[u8; BINARY_HEADER_SIZE] {
        &self.raw
    }

    pub fn endian(&self) -> Endian {
        self.endian
    }

    fn at(&self, byte: usize) -> &[u8] {
        &self.raw[byte - 3201..]
    }

    /// An integer field of 1, 2 or 4 bytes: signed, except the 1-byte revision fields and the
    /// 16-bit sample counts (3221, 3223), which are unsigned (as segyio reads them).
    pub fn field(&self, byte: usize, size: usize) -> i64 {
        let b = self.at(byte);
        match size {
            1 => b[0] as i64,
            2 if UNSIGNED_FIELDS.contains(&byte) => self.endian.u16(b) as i64,
            2 => self.endian.i16(b) as i64,
            _ => self.endian.i32(b) as i64,
        }
    }

    pub fn format_code(&self) -> i64 {
        self.field(byte::FORMAT, 2)
    }

    pub fn format(&self) -> Option<SampleFormat> {
        SampleFormat::from_code(self.format_code())
    }

    /// Sample interval in microseconds (or the unit of the vertical axis): the 16-bit field,
    /// or the rev 2 64-bit float at 3273 when the 16-bit field is zero.
    pub fn interval(&self) -> f64 {
        let short = self.field(byte::INTERVAL, 2);
        if short == 0 && self.revision().0 >= 2 {
            let ext = self.endian.f64(self.at(byte::EXT_INTERVAL));
            if ext.is_finite() && ext > 0.0 {
                return ext;
            }
        }
        short as f64
    }

    /// Samples per trace by segyio's rule.
    pub fn samples(&self) -> i64 {
        let short = self.endian.u16(self.at(byte::SAMPLES)) as i64;
        let ext = self.field(byte::EXT_SAMPLES, 4);
        if (short == 0 || self.raw[byte::REVISION - 3201] >= 2) && ext > 0 {
            return ext;
        }
        short
    }

    /// The 16-bit sample count alone, for when the rule above is contradicted by the file size.
    pub fn samples_short(&self) -> i64 {
        self.endian.u16(self.at(byte::SAMPLES)) as i64
    }

    /// (major, minor) revision; values that are no revision (rev 0 to 3) read as (0, 0).
    pub fn revision(&self) -> (u8, u8) {
        let major = self.raw[byte::REVISION - 3201];
        let minor = self.raw[byte::REVISION_MINOR - 3201];
        if major <= 3 {
            (major, minor)
        } else {
            (0, 0)
        }
    }

    pub fn fixed_length(&self) -> bool {
        self.field(byte::FIXED_LENGTH, 2) == 1
    }

    /// Number of extended textual headers: -1 means a variable number ended by an EndText stanza.
    pub fn extended_text_headers(&self) -> i64 {
        self.field(byte::EXT_TEXT_HEADERS, 2)
    }

    /// Additional 240-byte trace headers after each standard one (rev 2 only). Rev 2.0 stores the
    /// count in 4 bytes at 3507, rev 2.1 in 2 bytes at 3507 with the time basis code after it;
    /// both read the same way: the first 16-bit half when it is non-zero, else the second.
    pub fn additional_trace_headers(&self) -> u32 {
        if self.revision().0 < 2 {
            return 0;
        }
        let first = self.endian.u16(self.at(byte::ADDITIONAL_TRACE_HEADERS)) as u32;
        let second = self.endian.u16(self.at(byte::ADDITIONAL_TRACE_HEADERS + 2)) as u32;
        match self.endian {
            Endian::Big if first == 0 => second,
            _ => first,
        }
    }

    /// Number of 3200-byte trailer stanzas after the last trace (rev 2 only; 0 otherwise).
    pub fn trailer_stanzas(&self) -> i64 {
        if self.revision().0 < 2 {
            return 0;
        }
        self.field(byte::TRAILER_STANZAS, 4)
    }

    /// Every standard field by name, for `info --json` and oracle comparisons.
    pub fn fields(&self) -> Vec<(usize, &'static str, i64)> {
        BINARY_FIELDS
            .iter()
            .map(|&(b, name, size)| (b, name, self.field(b, size)))
            .collect()
    }
}

/// The byte order of a binary header: the rev 2 constant if present, otherwise the order in
/// which the format code is known and the sample count and interval are plausible. `None` when
/// neither order gives a known format code.
pub fn detect_endian(raw: &[u8; BINARY_HEADER_SIZE]) -> Option<Endian> {
    let constant = &raw[byte::BYTE_ORDER_CONSTANT - 3201..][..4];
    match constant {
        [1, 2, 3, 4] => return Some(Endian::Big),
        [4, 3, 2, 1] => return Some(Endian::Little),
        _ => {}
    }
    let score = |endian: Endian| {
        let h = BinaryHeader::new(*raw, endian);
        let mut s = 0;
        if h.format().is_some() {
            s += 4;
        }
        if (1..=1_000_000).contains(&h.samples()) {
            s += 2;
        }
        if (1..=100_000).contains(&h.field(byte::INTERVAL, 2)) {
            s += 1;
        }
        (s, h.format().is_some())
    };
    let (big, big_ok) = score(Endian::Big);
    let (little, little_ok) = score(Endian::Little);
    match (big_ok, little_ok) {
        (false, false) => None,
        _ if little > big => Some(Endian::Little),
        _ if big_ok => Some(Endian::Big),
        _ => Some(Endian::Little),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(endian: Endian, format: u16, samples: u16) -> [u8; BINARY_HEADER_SIZE] {
        let mut raw = [0u8; BINARY_HEADER_SIZE];
        endian.put_u16(&mut raw[byte::FORMAT - 3201..], format);
        endian.put_u16(&mut raw[byte::SAMPLES - 3201..], samples);
        endian.put_u16(&mut raw[byte::INTERVAL - 3201..], 4000);
        raw
    }

    #[test]
    fn detects_byte_order_from_plausible_fields() {
        for e in [Endian::Big, Endian::Little] {
            for f in [1, 2, 3, 5, 8, 16] {
                assert_eq!(
                    detect_endian(&header(e, f, 1500)),
                    Some(e),
                    "{e} format {f}"
                );
            }
        }
        assert_eq!(detect_endian(&header(Endian::Big, 99, 1500)), None);
    }

    #[test]
    fn rev2_constant_wins() {
        let mut raw = header(Endian::Little, 5, 10);
        raw[byte::BYTE_ORDER_CONSTANT - 3201..][..4].copy_from_slice(&[1, 2, 3, 4]);
        assert_eq!(detect_endian(&raw), Some(Endian::Big));
    }

    #[test]
    fn sample_count_rule_matches_segyio() {
        let mut raw = header(Endian::Big, 1, 60000);
        let h = BinaryHeader::new(raw, Endian::Big);
        assert_eq!(h.samples(), 60000, "the 16-bit count is unsigned");
        Endian::Big.put_u32(&mut raw[byte::EXT_SAMPLES - 3201..], 70000);
        raw[byte::REVISION - 3201] = 2;
        assert_eq!(BinaryHeader::new(raw, Endian::Big).samples(), 70000);
    }
}
