//! Textual file headers: the 3200-byte card images, EBCDIC or ASCII, and the extended ones.
//!
//! Owns encoding detection (EBCDIC vs ASCII, decided by which reading gives more printable
//! card text), the code page, and locating the end of a variable-length run of extended headers
//! (`((SEG: EndText))`).
//!
//! The code page is IBM037 mapped onto ISO-8859-1, except for five characters where seismic
//! software (segyio, and POSIX `dd conv=ascii` before it) uses other EBCDIC bytes: `[` 0x4A,
//! `!` 0x4F, `]` 0x5A, `^` 0x5F and `|` 0x6A. Those bytes decode to those characters (the IBM037
//! bytes for them decode too), and the characters encode to those bytes, so segyio reads the
//! headers seisocc writes as written.

/// Size of one textual header record.
pub const TEXT_HEADER_SIZE: usize = 3200;

/// The stanza that ends a variable-length run of extended textual headers (SEG-Y rev 1 and 2).
pub const END_TEXT_STANZA: &[u8] = b"((SEG: EndText))";

/// How a textual header is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TextEncoding {
    Ebcdic,
    Ascii,
}

/// IBM037 to ISO-8859-1, a bijection.
const IBM037_TO_LATIN1: [u8; 256] = [
    0x00, 0x01, 0x02, 0x03, 0x9C, 0x09, 0x86, 0x7F, 0x97, 0x8D, 0x8E, 0x0B, 0x0C, 0x0D, 0x0E, 0x0F,
    0x10, 0x11, 0x12, 0x13, 0x9D, 0x85, 0x08, 0x87, 0x18, 0x19, 0x92, 0x8F, 0x1C, 0x1D, 0x1E, 0x1F,
    0x80, 0x81, 0x82, 0x83, 0x84, 0x0A, 0x17, 0x1B, 0x88, 0x89, 0x8A, 0x8B, 0x8C, 0x05, 0x06, 0x07,
    0x90, 0x91, 0x16, 0x93, 0x94, 0x95, 0x96, 0x04, 0x98, 0x99, 0x9A, 0x9B, 0x14, 0x15, 0x9E, 0x1A,
    0x20, 0xA0, 0xE2, 0xE4, 0xE0, 0xE1, 0xE3, 0xE5, 0xE7, 0xF1, 0xA2, 0x2E, 0x3C, 0x28, 0x2B, 0x7C,
    0x26, 0xE9, 0xEA, 0xEB, 0xE8, 0xED, 0xEE, 0xEF, 0xEC, 0xDF, 0x21, 0x24, 0x2A, 0x29, 0x3B, 0xAC,
    0x2D, 0x2F, 0xC2, 0xC4, 0xC0, 0xC1, 0xC3, 0xC5, 0xC7, 0xD1, 0xA6, 0x2C, 0x25, 0x5F, 0x3E, 0x3F,
    0xF8, 0xC9, 0xCA, 0xCB, 0xC8, 0xCD, 0xCE, 0xCF, 0xCC, 0x60, 0x3A, 0x23, 0x40, 0x27, 0x3D, 0x22,
    0xD8, 0x61, 0x62, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0xAB, 0xBB, 0xF0, 0xFD, 0xFE, 0xB1,
    0xB0, 0x6A, 0x6B, 0x6C, 0x6D, 0x6E, 0x6F, 0x70, 0x71, 0x72, 0xAA, 0xBA, 0xE6, 0xB8, 0xC6, 0xA4,
    0xB5, 0x7E, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7A, 0xA1, 0xBF, 0xD0, 0xDD, 0xDE, 0xAE,
    0x5E, 0xA3, 0xA5, 0xB7, 0xA9, 0xA7, 0xB6, 0xBC, 0xBD, 0xBE, 0x5B, 0x5D, 0xAF, 0xA8, 0xB4, 0xD7,
    0x7B, 0x41, 0x42, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0xAD, 0xF4, 0xF6, 0xF2, 0xF3, 0xF5,
    0x7D, 0x4A, 0x4B, 0x4C, 0x4D, 0x4E, 0x4F, 0x50, 0x51, 0x52, 0xB9, 0xFB, 0xFC, 0xF9, 0xFA, 0xFF,
    0x5C, 0xF7, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5A, 0xB2, 0xD4, 0xD6, 0xD2, 0xD3, 0xD5,
    0x30, 0x31, 0x32, 0x33, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0xB3, 0xDB, 0xDC, 0xD9, 0xDA, 0x9F,
];

/// The five characters seismic software encodes differently from IBM037: (EBCDIC byte, char).
const SEISMIC_VARIANTS: [(u8, u8); 5] = [
    (0x4A, b'['),
    (0x4F, b'!'),
    (0x5A, b']'),
    (0x5F, b'^'),
    (0x6A, b'|'),
];

/// EBCDIC to ISO-8859-1: IBM037 with the seismic variants.
const EBCDIC_TO_LATIN1: [u8; 256] = {
    let mut table = IBM037_TO_LATIN1;
    let mut i = 0;
    while i < SEISMIC_VARIANTS.len() {
        table[SEISMIC_VARIANTS[i].0 as usize] = SEISMIC_VARIANTS[i].1;
        i += 1;
    }
    table
};

/// ISO-8859-1 to EBCDIC: the inverse of IBM037, with the seismic variants.
const LATIN1_TO_EBCDIC: [u8; 256] = {
    let mut inverse = [0u8; 256];
    let mut e = 0;
    while e < 256 {
        inverse[IBM037_TO_LATIN1[e] as usize] = e as u8;
        e += 1;
    }
    let mut i = 0;
    while i < SEISMIC_VARIANTS.len() {
        inverse[SEISMIC_VARIANTS[i].1 as usize] = SEISMIC_VARIANTS[i].0;
        i += 1;
    }
    inverse
};

/// Decodes EBCDIC bytes to ISO-8859-1 bytes.
pub fn ebcdic_to_latin1(bytes: &[u8]) -> Vec<u8> {
    bytes
        .iter()
        .map(|&b| EBCDIC_TO_LATIN1[b as usize])
        .collect()
}

/// Encodes ISO-8859-1 (or ASCII) bytes as EBCDIC.
pub fn latin1_to_ebcdic(bytes: &[u8]) -> Vec<u8> {
    bytes
        .iter()
        .map(|&b| LATIN1_TO_EBCDIC[b as usize])
        .collect()
}

fn printable_score(bytes: impl Iterator<Item = u8>) -> usize {
    bytes
        .filter(|&b| b.is_ascii_alphanumeric() || b == b' ' || b.is_ascii_punctuation())
        .count()
}

/// Decides whether a textual header is EBCDIC or ASCII: the reading with more printable card
/// characters wins; a tie (for example all zeros) counts as EBCDIC, the standard's encoding.
pub fn detect_encoding(record: &[u8]) -> TextEncoding {
    let ascii = printable_score(record.iter().copied());
    let ebcdic = printable_score(record.iter().map(|&b| EBCDIC_TO_LATIN1[b as usize]));
    if ascii > ebcdic {
        TextEncoding::Ascii
    } else {
        TextEncoding::Ebcdic
    }
}

/// A decoded textual header record.
#[derive(Clone, Debug)]
pub struct TextHeader {
    pub encoding: TextEncoding,
    /// The record as ISO-8859-1 bytes (3200 of them).
    pub bytes: Vec<u8>,
}

impl TextHeader {
    pub fn decode(record: &[u8]) -> TextHeader {
        let encoding = detect_encoding(record);
        let bytes = match encoding {
            TextEncoding::Ebcdic => ebcdic_to_latin1(record),
            TextEncoding::Ascii => record.to_vec(),
        };
        TextHeader { encoding, bytes }
    }

    /// The record as text lines of 80 characters (the card images), trailing blanks and control
    /// characters removed.
    pub fn lines(&self) -> Vec<String> {
        self.bytes
            .chunks(80)
            .map(|card| {
                let s: String = card
                    .iter()
                    .map(|&b| {
                        if b < 0x20 || (0x7F..0xA0).contains(&b) {
                            ' '
                        } else {
                            b as char
                        }
                    })
                    .collect();
                s.trim_end().to_string()
            })
            .collect()
    }

    /// Whether this record is the stanza that ends the extended headers: it starts with
    /// `((SEG: EndText))`, compared ignoring case and blanks (writers vary in both).
    pub fn is_end_text(&self) -> bool {
        let squeezed = |b: &[u8]| -> Vec<u8> {
            b.iter()
                .filter(|c| !c.is_ascii_whitespace())
                .map(u8::to_ascii_lowercase)
                .collect()
        };
        let want = squeezed(END_TEXT_STANZA);
        squeezed(&self.bytes[..self.bytes.len().min(160)]).starts_with(&want)
    }
}

/// Builds a 3200-byte textual header from lines (each cut or padded to 80 characters), encoded.
pub fn encode_text_header(lines: &[String], encoding: TextEncoding) -> Vec<u8> {
    let mut record = vec![b' '; TEXT_HEADER_SIZE];
    for (card, line) in record.chunks_mut(80).zip(lines) {
        for (dst, src) in card.iter_mut().zip(line.bytes().filter(|b| *b >= 0x20)) {
            *dst = src;
        }
    }
    match encoding {
        TextEncoding::Ebcdic => latin1_to_ebcdic(&record),
        TextEncoding::Ascii => record,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_page_round_trips_every_character() {
        assert_eq!(ebcdic_to_latin1(&[0xC3, 0xF1, 0x40, 0x81]), b"C1 a");
        assert_eq!(ebcdic_to_latin1(&[0x4A, 0x5A, 0xBA, 0xBB, 0x6A]), b"[][]|");
        assert_eq!(latin1_to_ebcdic(b"[]!^|"), [0x4A, 0x5A, 0x4F, 0x5F, 0x6A]);
        let ascii: Vec<u8> = (0x20..0x7F).collect();
        assert_eq!(ebcdic_to_latin1(&latin1_to_ebcdic(&ascii)), ascii);
    }

    #[test]
    fn detects_both_encodings() {
        let lines = vec!["C 1 CLIENT: SEISOCC TEST".to_string(), "C 2".to_string()];
        for enc in [TextEncoding::Ebcdic, TextEncoding::Ascii] {
            let rec = encode_text_header(&lines, enc);
            let h = TextHeader::decode(&rec);
            assert_eq!(h.encoding, enc);
            assert_eq!(h.lines()[0], lines[0]);
        }
    }

    #[test]
    fn end_text_stanza_found_in_either_case() {
        let rec = encode_text_header(&["((SEG: EndText))".to_string()], TextEncoding::Ebcdic);
        assert!(TextHeader::decode(&rec).is_end_text());
        let rec = encode_text_header(&["((  seg: endTEXt  ))".to_string()], TextEncoding::Ascii);
        assert!(TextHeader::decode(&rec).is_end_text());
        let rec = encode_text_header(
            &["C 1 see ((SEG: EndText)) below".to_string()],
            TextEncoding::Ascii,
        );
        assert!(!TextHeader::decode(&rec).is_end_text());
    }
}
