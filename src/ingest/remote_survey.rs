//! SEG-Y files on S3 for plans of ingest tasks: `seisocc plan ingest s3://bucket/survey.sgy`
//! reads the whole file once (ranged GETs of 64 MiB, several at a time) into a local copy to
//! infer its geometry, as a local plan reads the whole file; each task then fetches only the
//! file's headers and its own traces (runs of consecutive traces) into a sparse local file of
//! the survey's size, which the ordinary reader maps. A task needs the plan's recorded geometry
//! (a regular survey's: `segy::trace_index`) to know its traces without reading every header.

use std::collections::BTreeSet;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::segy::{Geometry, ReadOptions, SegyFile};
use crate::store::remote::{Remote, RemoteError, Requests, S3Url};

/// The largest range one GET asks for.
const PIECE: u64 = 64 << 20;
/// Traces closer than this are fetched in one range, the bytes between them with them: a
/// request costs about as much as a megabyte's transfer.
const GAP: u64 = 1 << 20;
/// The headers fetched before the layout is known: the textual, binary and extended headers and
/// the first trace's header (far less than this in any file seen).
const HEAD: u64 = 1 << 20;

/// A SEG-Y file's URL split into its bucket and key, when `name` is one.
pub fn url_of(name: &Path) -> Result<Option<S3Url>, RemoteError> {
    match crate::store::remote::Location::parse(&name.to_string_lossy())? {
        crate::store::remote::Location::S3(url) => Ok(Some(url)),
        crate::store::remote::Location::Local(_) => Ok(None),
    }
}

/// A survey on S3 and the local file its bytes are put in.
pub struct RemoteSurvey {
    remote: Arc<Remote>,
    pub local: PathBuf,
    pub len: u64,
}

impl RemoteSurvey {
    /// The survey at `url`, to be put in `local` (a sparse file of its size).
    pub fn open(url: &S3Url, endpoint: Option<&str>, local: &Path) -> Result<Self, RemoteError> {
        let remote = Remote::connect(url, endpoint)?;
        let len = remote.size("")?.ok_or_else(|| RemoteError::Request {
            url: url.to_string(),
            problem: "no such object".into(),
        })?;
        let file = std::fs::File::create(local).and_then(|f| f.set_len(len).map(|()| f));
        file.map_err(|e| RemoteError::Request {
            url: url.to_string(),
            problem: format!("cannot create the local copy {}: {e}", local.display()),
        })?;
        Ok(RemoteSurvey {
            remote,
            local: local.to_path_buf(),
            len,
        })
    }

    pub fn requests(&self) -> Requests {
        self.remote.requests()
    }

    /// Fetches `ranges` (sorted, disjoint) into the local file, each cut into pieces of at most
    /// 64 MiB, 8 at a time.
    pub fn fetch(&self, ranges: &[(u64, u64)]) -> Result<(), RemoteError> {
        use rayon::prelude::*;
        let pieces: Vec<(u64, u64)> = ranges
            .iter()
            .flat_map(|&(a, b)| {
                (a..b)
                    .step_by(PIECE as usize)
                    .map(move |s| (s, (s + PIECE).min(b)))
            })
            .collect();
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(&self.local)
            .map_err(|e| self.local_error(e))?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(8)
            .build()
            .map_err(|e| self.local_error(std::io::Error::other(e.to_string())))?;
        pool.install(|| {
            pieces.par_iter().try_for_each(|&(a, b)| {
                let bytes = self.remote.get_range("", a..b)?;
                file.write_all_at(&bytes, a)
                    .map_err(|e| self.local_error(e))
            })
        })
    }

    fn local_error(&self, e: std::io::Error) -> RemoteError {
        RemoteError::Request {
            url: self.remote.url().to_string(),
            problem: format!("cannot write the local copy {}: {e}", self.local.display()),
        }
    }

    /// The whole file (a plan's pass over every header).
    pub fn fetch_all(&self) -> Result<(), RemoteError> {
        self.fetch(&[(0, self.len)])
    }

    /// The file's headers and the traces of `columns` (brick columns of `brick` traces a side)
    /// that `geometry` places, then the file opened: what a task reads.
    pub fn fetch_columns(
        &self,
        options: &ReadOptions,
        geometry: &Geometry,
        columns: &[[usize; 2]],
        brick: usize,
    ) -> Result<SegyFile, crate::ingest::IngestError> {
        self.fetch(&[(0, HEAD.min(self.len))])?;
        let layout = SegyFile::open(&self.local, options)?.layout;
        let mut traces = BTreeSet::new();
        for c in columns {
            for il in c[0] * brick..((c[0] + 1) * brick).min(geometry.inlines.count) {
                for xl in c[1] * brick..((c[1] + 1) * brick).min(geometry.crosslines.count) {
                    if let Some(t) = geometry.trace_at(il, xl) {
                        traces.insert(t);
                    }
                }
            }
        }
        // Runs of traces at most GAP apart, one range each.
        let mut ranges: Vec<(u64, u64)> = Vec::new();
        for t in traces {
            let (a, b) = (
                layout.trace_offset(t),
                layout.trace_offset(t) + layout.trace_bytes as u64,
            );
            match ranges.last_mut() {
                Some(last) if a <= last.1 + GAP => last.1 = b,
                _ => ranges.push((a, b)),
            }
        }
        self.fetch(&ranges)?;
        Ok(SegyFile::open(&self.local, options)?)
    }
}
