//! Reading a buffer back to the host once a submission is done.

use super::context::GpuError;

/// Waits for submission `index`, maps `buffer` (MAP_READ) and returns its bytes. Safe beside
/// other threads polling the same device: the mapping callback may run in their poll.
pub fn read_back(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    index: wgpu::SubmissionIndex,
) -> Result<Vec<u8>, GpuError> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let err = |e: &dyn std::fmt::Display| GpuError::Device(e.to_string());
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        })
        .map_err(|e| err(&e))?;
    let mapped = loop {
        match rx.try_recv() {
            Ok(r) => break r,
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                device.poll(wgpu::PollType::Poll).map_err(|e| err(&e))?;
                std::thread::yield_now();
            }
            Err(e) => return Err(err(&e)),
        }
    };
    mapped.map_err(|e| err(&e))?;
    let view = slice.get_mapped_range().map_err(|e| err(&e))?;
    let bytes = view.to_vec();
    drop(view);
    buffer.unmap();
    Ok(bytes)
}
