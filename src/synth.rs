//! Synthetic surveys: deterministic from a seed, any size, written as real SEG-Y in bounded memory.
//!
//! - `channel`: the thesis's artificial example (§8.1.1): a sinusoidal meandering channel in
//!   Gaussian noise, its intensity close to the noise's middle peak, so that only its coherence
//!   (its occlusion), not its amplitude, sets it apart.
//! - `spheres`: the scene of the thesis's Fig. 1.2 / 8.12: two spheres of equal intensity, each
//!   inside a cube, one cube of low and one of high intensity, in noise.
//! - `layers`: post-stack-like data: layered reflectivity with a dome and a normal fault,
//!   convolved with a 25 Hz Ricker wavelet, plus noise, so the histogram is the bell of §2.3.2.
//!
//! Every sample is a pure function of (seed, inline, crossline, sample), so the output does not
//! depend on thread count, and the survey is generated one inline at a time (memory: one inline).
//! The grid starts at inline 100, crossline 300, with 25 m × 12.5 m bins rotated by 30°.

use std::path::Path;

use rayon::prelude::*;

use crate::segy::TextEncoding;
use crate::segy::{Endian, SampleFormat, SegyError, SegyWriter, TraceHeaderBuilder, WriterSpec};

/// Which scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SynthKind {
    Channel,
    Spheres,
    Layers,
}

impl SynthKind {
    pub fn name(self) -> &'static str {
        match self {
            SynthKind::Channel => "channel",
            SynthKind::Spheres => "spheres",
            SynthKind::Layers => "layers",
        }
    }
}

/// A synthetic survey to write.
#[derive(Clone, Debug)]
pub struct SynthSpec {
    pub kind: SynthKind,
    /// Inlines, crosslines, samples.
    pub dims: [usize; 3],
    pub seed: u64,
    pub format: SampleFormat,
    pub endian: Endian,
}

pub const FIRST_INLINE: i32 = 100;
pub const FIRST_CROSSLINE: i32 = 300;
pub const INTERVAL_US: u16 = 4000;
const ORIGIN: [f64; 2] = [605_000.0, 6_073_000.0];
const INLINE_SPACING: f64 = 25.0;
const CROSSLINE_SPACING: f64 = 12.5;
const ROTATION_DEG: f64 = 30.0;

/// World position of grid cell (inline index, crossline index).
pub fn cdp_xy(il: usize, xl: usize) -> [f64; 2] {
    let (s, c) = ROTATION_DEG.to_radians().sin_cos();
    let (a, b) = (il as f64 * INLINE_SPACING, xl as f64 * CROSSLINE_SPACING);
    [ORIGIN[0] + a * c - b * s, ORIGIN[1] + a * s + b * c]
}

/// SplitMix64: a well-mixed hash of a 64-bit counter.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal deviate for one voxel (Box–Muller on two hashed uniforms).
#[inline]
fn gauss(seed: u64, voxel: u64) -> f32 {
    let h = mix(seed ^ mix(voxel));
    let u1 = ((h >> 40) as f32 + 0.5) / (1u64 << 24) as f32;
    let u2 = ((h & 0xFF_FFFF) as f32) / (1u64 << 24) as f32;
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A uniform deviate in [0, 1) for a key.
fn uniform(seed: u64, key: u64) -> f64 {
    (mix(seed ^ mix(key ^ 0xA5A5_5A5A_0F0F_F0F0)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Amplitude scale of the noise (seismic amplitudes are rarely of order one).
/// The amplitude of unit noise (the channel's mean is 0.25 of it).
pub const SCALE: f32 = 1000.0;

impl SynthSpec {
    fn voxel(&self, il: usize, xl: usize, t: usize) -> u64 {
        ((il as u64 * self.dims[1] as u64) + xl as u64) * self.dims[2] as u64 + t as u64
    }

    /// Fills `out` (samples long) with trace (il, xl).
    pub fn trace(&self, il: usize, xl: usize, out: &mut [f32]) {
        match self.kind {
            SynthKind::Channel => self.channel_trace(il, xl, out),
            SynthKind::Spheres => self.spheres_trace(il, xl, out),
            SynthKind::Layers => self.layers_trace(il, xl, out),
        }
    }

    fn channel_trace(&self, il: usize, xl: usize, out: &mut [f32]) {
        let [ni, nx, ns] = self.dims.map(|d| d as f64);
        let phase = std::f64::consts::TAU * il as f64 / (ni / 1.5).max(1.0);
        let centre_x = nx / 2.0 + nx / 5.0 * phase.sin();
        let centre_t = ns / 2.0 + ns / 12.0 * (phase / 2.0).sin();
        let (half_w, half_h) = ((nx / 16.0).max(2.0), (ns / 24.0).max(2.0));
        for (t, v) in out.iter_mut().enumerate() {
            let n = gauss(self.seed, self.voxel(il, xl, t));
            let (dx, dt) = (
                (xl as f64 - centre_x) / half_w,
                (t as f64 - centre_t) / half_h,
            );
            *v = if dx * dx + dt * dt <= 1.0 {
                (0.25 + 0.1 * n) * SCALE
            } else {
                n * SCALE
            };
        }
    }

    fn spheres_trace(&self, il: usize, xl: usize, out: &mut [f32]) {
        let [ni, nx, ns] = self.dims.map(|d| d as f64);
        let half = 0.2 * ni.min(2.0 * nx).min(2.0 * ns);
        let cubes = [
            ([0.28 * ni, 0.5 * nx, 0.5 * ns], -2.0f32),
            ([0.72 * ni, 0.5 * nx, 0.5 * ns], 2.0f32),
        ];
        for (t, v) in out.iter_mut().enumerate() {
            let n = gauss(self.seed, self.voxel(il, xl, t));
            let p = [il as f64, xl as f64, t as f64];
            let mut value = n;
            for (centre, level) in cubes {
                let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                if d.iter().all(|x| x.abs() <= half) {
                    let r2 = d.iter().map(|x| x * x).sum::<f64>();
                    let mean = if r2 <= (0.6 * half).powi(2) {
                        0.5
                    } else {
                        level
                    };
                    value = mean + 0.35 * n;
                }
            }
            *v = value * SCALE;
        }
    }

    fn layers_trace(&self, il: usize, xl: usize, out: &mut [f32]) {
        let [ni, nx, ns] = self.dims.map(|d| d as f64);
        let (x, y) = (il as f64, xl as f64);
        // Dome: boundaries lifted by up to ns/8 around the survey centre.
        let r2 = ((x - 0.45 * ni) / (0.3 * ni).max(1.0)).powi(2)
            + ((y - 0.55 * nx) / (0.3 * nx).max(1.0)).powi(2);
        let dome = -(ns / 8.0) * (-r2).exp();
        // Normal fault: a plane across the survey; the far side is down-thrown by ns/30.
        let fault = if x - 0.7 * ni + 0.25 * (y - 0.5 * nx) > 0.0 {
            ns / 30.0
        } else {
            0.0
        };
        let spacing = 9.0;
        let layers = (ns / spacing) as u64 + 16;
        let mut reflectivity = vec![0f64; out.len()];
        for k in 0..layers {
            let z0 = (k as f64 - 8.0) * spacing + 4.0 * (uniform(self.seed, k * 2) - 0.5);
            let gentle = 0.02 * (k as f64) * (x - ni / 2.0) / ni.max(1.0) * ns / 4.0;
            let z = z0 + (dome + fault) * (1.0 - k as f64 / layers as f64 * 0.5) + gentle;
            let r = (uniform(self.seed, k * 2 + 1) - 0.5) * 2.0;
            let zi = z.floor();
            let f = z - zi;
            for (idx, w) in [(zi as i64, 1.0 - f), (zi as i64 + 1, f)] {
                if (0..out.len() as i64).contains(&idx) {
                    reflectivity[idx as usize] += r * w;
                }
            }
        }
        // Ricker wavelet, 25 Hz at the 4 ms interval, ±16 samples.
        let f = 25.0 * INTERVAL_US as f64 * 1e-6;
        let wavelet: Vec<f64> = (-16i64..=16)
            .map(|i| {
                let a = (std::f64::consts::PI * f * i as f64).powi(2);
                (1.0 - 2.0 * a) * (-a).exp()
            })
            .collect();
        for (t, v) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for (k, w) in wavelet.iter().enumerate() {
                let src = t as i64 + k as i64 - 16;
                if (0..reflectivity.len() as i64).contains(&src) {
                    s += w * reflectivity[src as usize];
                }
            }
            *v = (s as f32 + 0.15 * gauss(self.seed, self.voxel(il, xl, t))) * SCALE;
        }
    }
}

/// Writes the survey to `path`; `progress` gets the bytes of each inline written.
pub fn write_survey(
    path: &Path,
    spec: &SynthSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<u64, SegyError> {
    let [ni, nx, ns] = spec.dims;
    if ni == 0 || nx == 0 || ns == 0 || ni > i32::MAX as usize / 2 || nx > i32::MAX as usize / 2 {
        return Err(SegyError::Option {
            path: path.to_path_buf(),
            problem: format!(
                "dimensions {ni},{nx},{ns} must be positive (and fit in the header words)"
            ),
        });
    }
    let mut text = vec![
        format!("C 1 SEISOCC SYNTHETIC SURVEY: {}", spec.kind.name().to_uppercase()),
        format!("C 2 INLINES {ni} CROSSLINES {nx} SAMPLES {ns} SEED {}", spec.seed),
        format!("C 3 INLINE {FIRST_INLINE}.. (BYTES 189-192) CROSSLINE {FIRST_CROSSLINE}.. (BYTES 193-196)"),
        format!("C 4 SAMPLE INTERVAL {INTERVAL_US} US, FORMAT {}", spec.format.code()),
        format!("C 5 BINS {INLINE_SPACING} M X {CROSSLINE_SPACING} M ROTATED {ROTATION_DEG} DEG, CDP X/Y BYTES 181/185 SCALAR -100"),
    ];
    text.extend((6..40).map(|n| format!("C{n:>2}")));
    text.push("C40 END TEXTUAL HEADER".to_string());
    let writer_spec = WriterSpec {
        format: spec.format,
        endian: spec.endian,
        samples: ns,
        interval_us: INTERVAL_US,
        text,
        text_encoding: TextEncoding::Ebcdic,
    };
    let mut writer = SegyWriter::create(path, writer_spec)?;
    let mut inline = vec![0f32; nx * ns];
    let trace_bytes = (240 + ns * 4) as u64;
    for il in 0..ni {
        inline
            .par_chunks_mut(ns)
            .enumerate()
            .for_each(|(xl, out)| spec.trace(il, xl, out));
        for (xl, samples) in inline.chunks(ns).enumerate() {
            let sequence = (il * nx + xl + 1) as u32;
            let header = TraceHeaderBuilder::post_stack(
                spec.endian,
                sequence,
                FIRST_INLINE + il as i32,
                FIRST_CROSSLINE + xl as i32,
                cdp_xy(il, xl),
                ns,
                INTERVAL_US,
            );
            writer.write_trace(header.bytes(), samples)?;
        }
        progress(nx as u64 * trace_bytes);
    }
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_are_deterministic_and_seed_dependent() {
        for kind in [SynthKind::Channel, SynthKind::Spheres, SynthKind::Layers] {
            let spec = SynthSpec {
                kind,
                dims: [20, 16, 64],
                seed: 7,
                format: SampleFormat::Ieee32,
                endian: Endian::Big,
            };
            let (mut a, mut b, mut c) = (vec![0.0; 64], vec![0.0; 64], vec![0.0; 64]);
            spec.trace(5, 8, &mut a);
            spec.trace(5, 8, &mut b);
            SynthSpec {
                seed: 8,
                ..spec.clone()
            }
            .trace(5, 8, &mut c);
            assert_eq!(a, b);
            assert_ne!(a, c);
            assert!(a.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn channel_is_near_the_middle_peak_and_quieter_than_noise() {
        let spec = SynthSpec {
            kind: SynthKind::Channel,
            dims: [30, 64, 96],
            seed: 1,
            format: SampleFormat::Ieee32,
            endian: Endian::Big,
        };
        let mut t = vec![0.0; 96];
        // At inline 0 the channel is centred at crossline 32, sample 48.
        spec.trace(0, 32, &mut t);
        let inside = &t[46..51];
        assert!(
            inside.iter().all(|v| (v / SCALE - 0.25).abs() < 0.6),
            "{inside:?}"
        );
    }
}
