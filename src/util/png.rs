//! PNG images: encoded into any writer ([`encode_rgb`], what the server sends), or written as
//! files whole or not at all ([`write_rgb`], through [`bricks::durable::write_whole`], synced).

use std::path::Path;

use bricks::durable::{write_whole, Durability};
use bricks::FileError;

/// Encodes 8-bit RGB pixels (`width × height × 3` bytes, rows from the top) as PNG into `w`.
pub fn encode_rgb(
    w: impl std::io::Write,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> std::io::Result<()> {
    let mut enc = png::Encoder::new(w, width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(std::io::Error::other)?;
    writer
        .write_image_data(rgb)
        .map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)
}

/// Writes 8-bit RGB pixels as a PNG file.
pub fn write_rgb(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<(), FileError> {
    write_whole(path, Durability::Synced, |w| {
        encode_rgb(w, width, height, rgb)
    })
    .map(|_| ())
}
