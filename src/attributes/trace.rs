//! Complex-trace attributes of one trace (thesis §2.3.3, formulas 2.3–2.6): the analytic signal
//! z = x + iH\[x\] by the FFT (the discrete Hilbert transform as scipy.signal.hilbert computes it:
//! an N-point FFT, positive frequencies doubled, negative ones zeroed), then
//! - envelope a = |z|;
//! - instantaneous phase φ = arg z, radians in (−π, π];
//! - instantaneous frequency f = (1/2π) dφ/dt in Hz, from the analytic signal itself:
//!   (arg(z\[n+1\]·conj z\[n\]) + arg(z\[n\]·conj z\[n−1\])) / (2·2π·dt) in the interior (one-sided
//!   at the ends): the central difference of the unwrapped phase, each step's phase change
//!   taken in (−π, π] as unwrapping does, without unwrapping the whole trace (numpy's
//!   `gradient(unwrap(angle(z)))`, up to the Nyquist frequency);
//! - sweetness s = a / √max(|f|, f_floor), with f_floor = 1% of the Nyquist frequency: the guard
//!   where f → 0 (a constant or dead trace), so that s stays finite.
//!
//! Everything is computed in f64; a trace with an invalid sample (NaN, ±Inf) gives NaN.

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// Which attribute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Attribute {
    Envelope,
    Phase,
    Frequency,
    Sweetness,
}

impl Attribute {
    pub const ALL: [Attribute; 4] = [
        Attribute::Envelope,
        Attribute::Phase,
        Attribute::Frequency,
        Attribute::Sweetness,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Attribute::Envelope => "envelope",
            Attribute::Phase => "phase",
            Attribute::Frequency => "frequency",
            Attribute::Sweetness => "sweetness",
        }
    }

    /// Its unit, for the store's attributes.
    pub fn unit(self) -> &'static str {
        match self {
            Attribute::Envelope | Attribute::Sweetness => "amplitude (sweetness: amplitude/√Hz)",
            Attribute::Phase => "radians",
            Attribute::Frequency => "Hz",
        }
    }
}

/// Per-thread FFT plans and buffers for traces of one length.
pub struct Analytic {
    forward: std::sync::Arc<dyn rustfft::Fft<f64>>,
    inverse: std::sync::Arc<dyn rustfft::Fft<f64>>,
    buf: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl Analytic {
    pub fn new(n: usize) -> Analytic {
        let mut planner = FftPlanner::new();
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        let len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        Analytic {
            forward,
            inverse,
            buf: vec![Complex::default(); n],
            scratch: vec![Complex::default(); len],
        }
    }

    /// The analytic signal of `trace` (of the planned length), in the buffer returned.
    pub fn signal(&mut self, trace: &[f32]) -> &[Complex<f64>] {
        let n = self.buf.len();
        for (b, &x) in self.buf.iter_mut().zip(trace) {
            *b = Complex::new(x as f64, 0.0);
        }
        self.forward
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        // scipy.signal.hilbert's weights: 1 at DC (and Nyquist for even N), 2 for positive
        // frequencies, 0 for negative ones; the inverse FFT's 1/N folded in.
        let half = n.div_ceil(2);
        for (k, b) in self.buf.iter_mut().enumerate() {
            let w = if k == 0 || (n % 2 == 0 && k == n / 2) {
                1.0
            } else if k < half {
                2.0
            } else {
                0.0
            };
            *b *= w / n as f64;
        }
        self.inverse
            .process_with_scratch(&mut self.buf, &mut self.scratch);
        &self.buf
    }

    /// `attribute` of `trace` into `out`; `dt` is the sample interval in seconds.
    pub fn attribute(&mut self, attribute: Attribute, trace: &[f32], dt: f64, out: &mut [f32]) {
        if trace.iter().any(|v| !v.is_finite()) {
            out.fill(f32::NAN);
            return;
        }
        let n = trace.len();
        let z = self.signal(trace);
        // The phase change from sample j to j + 1, in (−π, π] (0 where the signal vanishes:
        // atan2(0, 0)).
        let step = |j: usize| (z[j + 1] * z[j].conj()).arg();
        let frequency = |i: usize| -> f64 {
            if n < 2 {
                return 0.0;
            }
            let turn = match i {
                0 => step(0),
                i if i == n - 1 => step(n - 2),
                i => (step(i) + step(i - 1)) / 2.0,
            };
            turn / (std::f64::consts::TAU * dt)
        };
        let floor = 0.01 * 0.5 / dt;
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = match attribute {
                Attribute::Envelope => z[i].norm(),
                Attribute::Phase => {
                    if z[i].norm() == 0.0 {
                        0.0
                    } else {
                        z[i].arg()
                    }
                }
                Attribute::Frequency => frequency(i),
                Attribute::Sweetness => z[i].norm() / frequency(i).abs().max(floor).sqrt(),
            } as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chirp_has_its_instantaneous_frequency() {
        // f(t) = 10 + 40 t Hz over 1 s at 2 ms: phase 2π(10 t + 20 t²).
        let (n, dt) = (500, 0.002);
        let trace: Vec<f32> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                (std::f64::consts::TAU * (10.0 * t + 20.0 * t * t)).cos() as f32
            })
            .collect();
        let mut a = Analytic::new(n);
        let mut f = vec![0f32; n];
        a.attribute(Attribute::Frequency, &trace, dt, &mut f);
        let mut env = vec![0f32; n];
        a.attribute(Attribute::Envelope, &trace, dt, &mut env);
        // Away from the ends (the FFT's wrap-around), within 1 Hz and envelope within 5%.
        for i in 50..n - 50 {
            let want = 10.0 + 40.0 * i as f64 * dt;
            assert!(
                (f[i] as f64 - want).abs() < 1.0,
                "sample {i}: {} Hz, want {want}",
                f[i]
            );
            assert!(
                (env[i] - 1.0).abs() < 0.05,
                "sample {i}: envelope {}",
                env[i]
            );
        }
    }

    #[test]
    fn dead_constant_and_spike_traces_stay_finite() {
        let n = 64;
        let mut spike = vec![0f32; n];
        spike[20] = 1e6;
        for trace in [vec![0f32; n], vec![3.5f32; n], spike, vec![1.0f32; 1]] {
            let mut a = Analytic::new(trace.len());
            for attr in Attribute::ALL {
                let mut out = vec![0f32; trace.len()];
                a.attribute(attr, &trace, 0.004, &mut out);
                assert!(
                    out.iter().all(|v| v.is_finite()),
                    "{attr:?} of {trace:?}: {out:?}"
                );
            }
        }
        let mut out = vec![0f32; 3];
        Analytic::new(3).attribute(Attribute::Envelope, &[1.0, f32::NAN, 2.0], 0.004, &mut out);
        assert!(out.iter().all(|v| v.is_nan()));
    }
}
