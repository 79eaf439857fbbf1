//! Colour maps over [0, 1]: viridis (matplotlib's), the seismic blue–white–red of polarity
//! displays, greys. The spectrum, the slices, the transfer functions and the thumbnails of
//! mapping selection all draw through here.

/// A colour map over [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Colormap {
    Seismic,
    Greys,
    Viridis,
}

impl Colormap {
    /// RGB in [0, 1] of `t` in [0, 1].
    pub fn rgb(self, t: f64) -> [f64; 3] {
        let t = t.clamp(0.0, 1.0);
        match self {
            // Blue (low) through white (0.5) to red (high), as seismic displays colour polarity.
            Colormap::Seismic => {
                if t < 0.5 {
                    let u = t / 0.5;
                    [u, u, 0.55 + 0.45 * u]
                } else {
                    let u = (t - 0.5) / 0.5;
                    [1.0 - 0.45 * u, 1.0 - u, 1.0 - u]
                }
            }
            Colormap::Greys => [t, t, t],
            Colormap::Viridis => viridis(t).map(|c| c as f64 / 255.0),
        }
    }
}

/// Viridis at eleven evenly spaced points (matplotlib's colour map), interpolated linearly.
const VIRIDIS: [[u8; 3]; 11] = [
    [68, 1, 84],
    [72, 36, 117],
    [65, 68, 135],
    [53, 95, 141],
    [42, 120, 142],
    [33, 145, 140],
    [34, 168, 132],
    [68, 191, 112],
    [122, 209, 81],
    [189, 223, 38],
    [253, 231, 37],
];

/// The colour of `t` in [0, 1].
pub fn viridis(t: f64) -> [u8; 3] {
    let x = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [0, 1, 2].map(|c| (a[c] as f64 + (b[c] as f64 - a[c] as f64) * f).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends_and_middle() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(0.5), [33, 145, 140]);
        assert_eq!(viridis(-1.0), viridis(0.0));
    }
}
