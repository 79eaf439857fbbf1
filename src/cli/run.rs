//! What every command shares when it runs: its worker threads, and the exit code an error
//! maps to (0 done, 1 a failure of the system, 2 bad input or usage).

use std::process::ExitCode;

use bricks::BrickError;
use seisocc::attributes::AttributeError;
use seisocc::export::ExportError;
use seisocc::ingest::raw::ImportError;
use seisocc::ingest::IngestError;
use seisocc::occlusion::OcclusionError;
use seisocc::render::RenderError;
use seisocc::segy::SegyError;
use seisocc::spectrum::SpectrumError;

/// An ingest error, kept whole so that its exit code can be chosen.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct IngestFailure(pub IngestError);

/// A usage mistake the clap layer cannot see (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Runs `work` on `threads` worker threads (default: rayon's pool, one per core).
pub fn with_threads<T>(threads: Option<usize>, work: impl FnOnce() -> T + Send) -> anyhow::Result<T>
where
    T: Send,
{
    use anyhow::Context;
    Ok(match threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .context("cannot start worker threads")?
            .install(work),
        None => work(),
    })
}

/// 2 where anything in the error's chain says the input is at fault, else 1.
pub fn exit_code(e: &anyhow::Error) -> ExitCode {
    let bad_input = e.chain().any(|c| {
        c.downcast_ref::<SegyError>()
            .is_some_and(SegyError::is_bad_input)
            || c.downcast_ref::<IngestFailure>()
                .is_some_and(|f| f.0.is_bad_input())
            || c.downcast_ref::<OcclusionError>()
                .is_some_and(OcclusionError::is_bad_input)
            || c.downcast_ref::<BadInput>().is_some()
            || c.downcast_ref::<ExportError>()
                .is_some_and(ExportError::is_bad_input)
            || c.downcast_ref::<ImportError>()
                .is_some_and(ImportError::is_bad_input)
            || c.downcast_ref::<AttributeError>()
                .is_some_and(AttributeError::is_bad_input)
            || c.downcast_ref::<RenderError>()
                .is_some_and(RenderError::is_bad_input)
            || c.downcast_ref::<seisocc::adaptive::AdaptiveError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<SpectrumError>()
                .is_some_and(SpectrumError::is_bad_input)
            || c.downcast_ref::<seisocc::serve::ServeError>()
                .is_some_and(|e| {
                    !matches!(
                        e,
                        seisocc::serve::ServeError::Listen { .. }
                            | seisocc::serve::ServeError::Runtime(_)
                    )
                })
            || c.downcast_ref::<BrickError>()
                .is_some_and(|b| !matches!(b, BrickError::Io(_)))
    });
    ExitCode::from(if bad_input { 2 } else { 1 })
}
