//! Helpers the stages share, none of them a stage: one-pass statistics with percentiles
//! ([`stats`]) and exact sums ([`exact_sum`]), per-thread accumulators for rayon folds
//! ([`per_thread`]), buffers on huge pages ([`huge_pages`]), colour maps ([`colormap`]), a
//! bitmap font and axis ticks for the pictures' labels ([`font`], [`ticks`]), PNG files
//! written whole or not at all ([`png`]), a named failure for a mapped input that fails ([`mapped`]), JSON numbers ([`json`]) and sizes as users write them ([`size`]). Files written whole go
//! through [`bricks::durable::StagedFile`].

pub mod colormap;
pub mod exact_sum;
pub mod font;
pub mod huge_pages;
pub mod json;
pub mod mapped;
pub mod per_thread;
pub mod png;
pub mod size;
pub mod stats;
pub mod ticks;
