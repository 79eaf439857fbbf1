//! A survey's table from grid cell to trace: listed cell by cell, or, for a survey whose every
//! cell holds a trace in file order along its lines, the affine rule it follows
//! (trace = first + il·per_inline + xl·per_crossline), which a plan of tasks records in three
//! numbers so that no task reads every trace header again (`ingest/tasks.rs`).

use serde::{Deserialize, Serialize};

/// Marks an empty cell of a listed table.
pub(crate) const NO_TRACE: u64 = u64::MAX;

/// The affine rule of a full, regular survey's table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AffineIndex {
    pub first: u64,
    pub per_inline: i64,
    pub per_crossline: i64,
}

/// Cell (il, xl) → trace, inline-major over `crosslines` cells a line.
#[derive(Clone, Debug)]
pub(crate) enum TraceIndex {
    Listed(Vec<u64>),
    Affine {
        rule: AffineIndex,
        inlines: usize,
        crosslines: usize,
    },
}

impl TraceIndex {
    pub fn get(&self, il: usize, xl: usize, crosslines: usize) -> Option<u64> {
        match self {
            TraceIndex::Listed(v) => {
                let t = *v.get(il * crosslines + xl)?;
                (t != NO_TRACE).then_some(t)
            }
            TraceIndex::Affine {
                rule,
                inlines,
                crosslines,
            } => (il < *inlines && xl < *crosslines).then(|| {
                (rule.first as i64 + il as i64 * rule.per_inline + xl as i64 * rule.per_crossline)
                    as u64
            }),
        }
    }

    /// Whether cell `cell` (inline-major) holds a trace.
    pub fn has(&self, cell: usize) -> bool {
        match self {
            TraceIndex::Listed(v) => v.get(cell).is_some_and(|&t| t != NO_TRACE),
            TraceIndex::Affine {
                inlines,
                crosslines,
                ..
            } => cell < inlines * crosslines,
        }
    }

    /// The affine rule the table follows, if every cell holds a trace and it does.
    pub fn affine(&self, inlines: usize, crosslines: usize) -> Option<AffineIndex> {
        let v = match self {
            TraceIndex::Affine { rule, .. } => return Some(*rule),
            TraceIndex::Listed(v) => v,
        };
        if inlines == 0 || crosslines == 0 || v.len() != inlines * crosslines {
            return None;
        }
        let at = |c: usize| v[c] as i128;
        let first = at(0);
        let per_crossline = if crosslines > 1 { at(1) - first } else { 0 };
        let per_inline = if inlines > 1 {
            at(crosslines) - first
        } else {
            0
        };
        let follows = v.iter().enumerate().all(|(c, &t)| {
            let (il, xl) = ((c / crosslines) as i128, (c % crosslines) as i128);
            t != NO_TRACE && t as i128 == first + il * per_inline + xl * per_crossline
        });
        let fits = |x: i128| i64::try_from(x).ok();
        match (follows, fits(per_inline), fits(per_crossline)) {
            (true, Some(per_inline), Some(per_crossline)) => Some(AffineIndex {
                first: first as u64,
                per_inline,
                per_crossline,
            }),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_rule_of_full_regular_tables_only() {
        // 3 inlines of 4 crosslines, inline-sorted, then crossline-sorted.
        let inline_sorted = TraceIndex::Listed((0..12).collect());
        let rule = inline_sorted.affine(3, 4).unwrap();
        assert_eq!((rule.first, rule.per_inline, rule.per_crossline), (0, 4, 1));
        let by_crossline: Vec<u64> = (0..12).map(|c| ((c % 4) * 3 + c / 4) as u64).collect();
        let rule = TraceIndex::Listed(by_crossline.clone())
            .affine(3, 4)
            .unwrap();
        assert_eq!((rule.per_inline, rule.per_crossline), (1, 3));
        let affine = TraceIndex::Affine {
            rule,
            inlines: 3,
            crosslines: 4,
        };
        for (c, &t) in by_crossline.iter().enumerate() {
            assert_eq!(affine.get(c / 4, c % 4, 4), Some(t));
        }
        assert_eq!(affine.get(3, 0, 4), None);
        let mut holed = by_crossline.clone();
        holed[5] = NO_TRACE;
        assert!(TraceIndex::Listed(holed).affine(3, 4).is_none());
        let mut swapped = by_crossline;
        swapped.swap(2, 3);
        assert!(TraceIndex::Listed(swapped).affine(3, 4).is_none());
    }
}
