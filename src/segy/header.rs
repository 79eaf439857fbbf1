//! The 240-byte standard trace header: every field of SEG-Y rev 1, read in the file's byte order.
//!
//! Byte positions are 1-based within the trace header, as the standard and segyio number them;
//! names follow segyio's `TraceField`, so that scripts moving between the tools find the same
//! words. Fields are two's complement integers of 2 or 4 bytes, the sample count unsigned.

use super::format::Endian;

/// Size of a standard trace header (and of each additional one in rev 2).
pub const TRACE_HEADER_SIZE: usize = 240;

/// Byte positions of the fields used by name.
pub mod byte {
    pub const OFFSET: usize = 37;
    pub const CDP: usize = 21;
    pub const SOURCE_GROUP_SCALAR: usize = 71;
    pub const DELAY_RECORDING_TIME: usize = 109;
    pub const SAMPLE_COUNT: usize = 115;
    pub const SAMPLE_INTERVAL: usize = 117;
    pub const CDP_X: usize = 181;
    pub const CDP_Y: usize = 185;
    pub const INLINE_3D: usize = 189;
    pub const CROSSLINE_3D: usize = 193;
    /// Scalar applied to the times (delay) at 105–110 (rev 1 byte 215).
    pub const TIME_SCALAR: usize = 215;
}

/// Every standard field: (byte, name, size in bytes).
pub const TRACE_FIELDS: &[(usize, &str, usize)] = &[
    (1, "TRACE_SEQUENCE_LINE", 4),
    (5, "TRACE_SEQUENCE_FILE", 4),
    (9, "FieldRecord", 4),
    (13, "TraceNumber", 4),
    (17, "EnergySourcePoint", 4),
    (21, "CDP", 4),
    (25, "CDP_TRACE", 4),
    (29, "TraceIdentificationCode", 2),
    (31, "NSummedTraces", 2),
    (33, "NStackedTraces", 2),
    (35, "DataUse", 2),
    (37, "offset", 4),
    (41, "ReceiverGroupElevation", 4),
    (45, "SourceSurfaceElevation", 4),
    (49, "SourceDepth", 4),
    (53, "ReceiverDatumElevation", 4),
    (57, "SourceDatumElevation", 4),
    (61, "SourceWaterDepth", 4),
    (65, "GroupWaterDepth", 4),
    (69, "ElevationScalar", 2),
    (71, "SourceGroupScalar", 2),
    (73, "SourceX", 4),
    (77, "SourceY", 4),
    (81, "GroupX", 4),
    (85, "GroupY", 4),
    (89, "CoordinateUnits", 2),
    (91, "WeatheringVelocity", 2),
    (93, "SubWeatheringVelocity", 2),
    (95, "SourceUpholeTime", 2),
    (97, "GroupUpholeTime", 2),
    (99, "SourceStaticCorrection", 2),
    (101, "GroupStaticCorrection", 2),
    (103, "TotalStaticApplied", 2),
    (105, "LagTimeA", 2),
    (107, "LagTimeB", 2),
    (109, "DelayRecordingTime", 2),
    (111, "MuteTimeStart", 2),
    (113, "MuteTimeEND", 2),
    (115, "TRACE_SAMPLE_COUNT", 2),
    (117, "TRACE_SAMPLE_INTERVAL", 2),
    (119, "GainType", 2),
    (121, "InstrumentGainConstant", 2),
    (123, "InstrumentInitialGain", 2),
    (125, "Correlated", 2),
    (127, "SweepFrequencyStart", 2),
    (129, "SweepFrequencyEnd", 2),
    (131, "SweepLength", 2),
    (133, "SweepType", 2),
    (135, "SweepTraceTaperLengthStart", 2),
    (137, "SweepTraceTaperLengthEnd", 2),
    (139, "TaperType", 2),
    (141, "AliasFilterFrequency", 2),
    (143, "AliasFilterSlope", 2),
    (145, "NotchFilterFrequency", 2),
    (147, "NotchFilterSlope", 2),
    (149, "LowCutFrequency", 2),
    (151, "HighCutFrequency", 2),
    (153, "LowCutSlope", 2),
    (155, "HighCutSlope", 2),
    (157, "YearDataRecorded", 2),
    (159, "DayOfYear", 2),
    (161, "HourOfDay", 2),
    (163, "MinuteOfHour", 2),
    (165, "SecondOfMinute", 2),
    (167, "TimeBaseCode", 2),
    (169, "TraceWeightingFactor", 2),
    (171, "GeophoneGroupNumberRoll1", 2),
    (173, "GeophoneGroupNumberFirstTraceOrigField", 2),
    (175, "GeophoneGroupNumberLastTraceOrigField", 2),
    (177, "GapSize", 2),
    (179, "OverTravel", 2),
    (181, "CDP_X", 4),
    (185, "CDP_Y", 4),
    (189, "INLINE_3D", 4),
    (193, "CROSSLINE_3D", 4),
    (197, "ShotPoint", 4),
    (201, "ShotPointScalar", 2),
    (203, "TraceValueMeasurementUnit", 2),
    (205, "TransductionConstantMantissa", 4),
    (209, "TransductionConstantPower", 2),
    (211, "TransductionUnit", 2),
    (213, "TraceIdentifier", 2),
    (215, "ScalarTraceHeader", 2),
    (217, "SourceType", 2),
    (219, "SourceEnergyDirectionMantissa", 4),
    (223, "SourceEnergyDirectionExponent", 2),
    (225, "SourceMeasurementMantissa", 4),
    (229, "SourceMeasurementExponent", 2),
    (231, "SourceMeasurementUnit", 2),
];

/// Size of the field at `byte`, or `None` where no standard field starts there.
pub fn field_size(byte: usize) -> Option<usize> {
    TRACE_FIELDS
        .iter()
        .find(|(b, _, _)| *b == byte)
        .map(|&(_, _, s)| s)
}

/// A borrowed trace header in a known byte order.
#[derive(Clone, Copy)]
pub struct TraceHeader<'a> {
    raw: &'a [u8],
    endian: Endian,
}

impl<'a> TraceHeader<'a> {
    /// `raw` must hold at least [`TRACE_HEADER_SIZE`] bytes.
    pub fn new(raw: &'a [u8], endian: Endian) -> TraceHeader<'a> {
        debug_assert!(raw.len() >= TRACE_HEADER_SIZE);
        TraceHeader { raw, endian }
    }

    pub fn raw(&self) -> &'a [u8] {
        &self.raw[..TRACE_HEADER_SIZE]
    }

    /// The integer of `size` (2 or 4) bytes at 1-based `byte`: signed, except the sample count
    /// (115–116), which is unsigned as segyio reads it.
    pub fn field(&self, byte: usize, size: usize) -> i32 {
        let b = &self.raw[byte - 1..];
        match size {
            2 if byte == byte::SAMPLE_COUNT => self.endian.u16(b) as i32,
            2 => self.endian.i16(b) as i32,
            _ => self.endian.i32(b),
        }
    }

    /// A 4-byte field (inline, crossline, offset and other user-chosen key bytes).
    pub fn word(&self, byte: usize) -> i32 {
        self.field(byte, 4)
    }

    /// The coordinate scalar at 71 applied to `value`: positive multiplies, negative divides,
    /// zero means one.
    pub fn scaled_coordinate(&self, value: i32) -> f64 {
        apply_scalar(value, self.field(byte::SOURCE_GROUP_SCALAR, 2))
    }

    pub fn cdp_x(&self) -> f64 {
        self.scaled_coordinate(self.word(byte::CDP_X))
    }

    pub fn cdp_y(&self) -> f64 {
        self.scaled_coordinate(self.word(byte::CDP_Y))
    }

    /// Samples in this trace (bytes 115–116, unsigned).
    pub fn sample_count(&self) -> u16 {
        self.endian.u16(&self.raw[byte::SAMPLE_COUNT - 1..])
    }

    pub fn sample_interval(&self) -> i32 {
        self.field(byte::SAMPLE_INTERVAL, 2)
    }

    /// The delay recording time (109–110) with the time scalar (215–216) applied, in ms.
    pub fn delay_ms(&self) -> f64 {
        apply_scalar(
            self.field(byte::DELAY_RECORDING_TIME, 2),
            self.field(byte::TIME_SCALAR, 2),
        )
    }
}

/// Applies a SEG-Y scalar: positive multiplies, negative divides, zero means one.
pub fn apply_scalar(value: i32, scalar: i32) -> f64 {
    match scalar {
        s if s > 0 => value as f64 * s as f64,
        s if s < 0 => value as f64 / -(s as f64),
        _ => value as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_table_tiles_the_header_without_overlap() {
        let mut end = 1;
        for &(b, name, size) in TRACE_FIELDS {
            assert_eq!(b, end, "{name} starts where the previous field ends");
            end = b + size;
        }
        assert_eq!(end, 233, "fields run to the unassigned bytes 233–240");
    }

    #[test]
    fn scalars_apply_both_ways() {
        assert_eq!(apply_scalar(1234, -100), 12.34);
        assert_eq!(apply_scalar(12, 10), 120.0);
        assert_eq!(apply_scalar(7, 0), 7.0);
    }
}
