//! k-means on the points of a spectrum (intensity, occlusion), deterministic: k-means++ seeding
//! from a seeded SplitMix64 stream, then Lloyd iterations until no point changes cluster. The
//! rating of a visibility mapping (thesis §6.3.2) is the variance of the cluster centres'
//! occlusion: the more the clusters spread along the occlusion axis, the better the mapping
//! separates structures of similar intensity.

/// Clusters of a spectrum.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Clusters {
    /// Centres (intensity, occlusion), by increasing occlusion.
    pub centres: Vec<[f64; 2]>,
    /// Points per cluster, in the same order.
    pub sizes: Vec<usize>,
    pub iterations: usize,
}

impl Clusters {
    /// The population variance of the centres' occlusion.
    pub fn occlusion_variance(&self) -> f64 {
        let n = self.centres.len() as f64;
        if n == 0.0 {
            return 0.0;
        }
        let mean = self.centres.iter().map(|c| c[1]).sum::<f64>() / n;
        self.centres
            .iter()
            .map(|c| (c[1] - mean).powi(2))
            .sum::<f64>()
            / n
    }
}

/// SplitMix64: a seeded stream of uniform u64.
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// k-means of `points` (k at most the number of distinct points), seeded by `seed`.
pub fn kmeans(points: &[[f64; 2]], k: usize, seed: u64) -> Clusters {
    let mut rng = SplitMix(seed);
    let mut centres: Vec<[f64; 2]> = Vec::with_capacity(k);
    if points.is_empty() || k == 0 {
        return Clusters {
            centres,
            sizes: Vec::new(),
            iterations: 0,
        };
    }
    // k-means++: each next centre drawn with probability ∝ its squared distance to the nearest.
    centres.push(points[(rng.next_u64() % points.len() as u64) as usize]);
    let mut nearest: Vec<f64> = points.iter().map(|p| d2(*p, centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        if total <= 0.0 {
            break; // fewer distinct points than k
        }
        let mut x = rng.next_f64() * total;
        let mut pick = points.len() - 1;
        for (i, w) in nearest.iter().enumerate() {
            if x < *w {
                pick = i;
                break;
            }
            x -= w;
        }
        let c = points[pick];
        centres.push(c);
        for (n, p) in nearest.iter_mut().zip(points) {
            *n = n.min(d2(*p, c));
        }
    }
    let mut assign = vec![usize::MAX; points.len()];
    let mut iterations = 0;
    loop {
        iterations += 1;
        let mut changed = false;
        for (a, p) in assign.iter_mut().zip(points) {
            let best = (0..centres.len())
                .min_by(|&i, &j| d2(*p, centres[i]).total_cmp(&d2(*p, centres[j])))
                .unwrap_or(0);
            if *a != best {
                *a = best;
                changed = true;
            }
        }
        let mut sums = vec![[0.0f64; 3]; centres.len()];
        for (a, p) in assign.iter().zip(points) {
            sums[*a][0] += p[0];
            sums[*a][1] += p[1];
            sums[*a][2] += 1.0;
        }
        for (c, s) in centres.iter_mut().zip(&sums) {
            if s[2] > 0.0 {
                *c = [s[0] / s[2], s[1] / s[2]];
            }
        }
        if !changed || iterations >= 300 {
            break;
        }
    }
    let mut sizes = vec![0usize; centres.len()];
    for a in &assign {
        sizes[*a] += 1;
    }
    let mut order: Vec<usize> = (0..centres.len()).collect();
    order.sort_by(|&i, &j| centres[i][1].total_cmp(&centres[j][1]));
    Clusters {
        centres: order.iter().map(|&i| centres[i]).collect(),
        sizes: order.iter().map(|&i| sizes[i]).collect(),
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs() -> Vec<[f64; 2]> {
        let mut rng = SplitMix(7);
        let mut pts = Vec::new();
        for (cx, cy) in [(0.2, 0.1), (0.5, 0.5), (0.8, 0.9)] {
            for _ in 0..200 {
                pts.push([
                    cx + 0.05 * (rng.next_f64() - 0.5),
                    cy + 0.05 * (rng.next_f64() - 0.5),
                ]);
            }
        }
        pts
    }

    #[test]
    fn finds_separated_blobs_and_is_deterministic() {
        let pts = blobs();
        let a = kmeans(&pts, 3, 42);
        assert_eq!(a, kmeans(&pts, 3, 42), "the same seed, the same clusters");
        assert_eq!(a.sizes, vec![200, 200, 200]);
        for (c, want) in a.centres.iter().zip([0.1, 0.5, 0.9]) {
            assert!((c[1] - want).abs() < 0.01, "{:?}", a.centres);
        }
        // The centres' occlusion 0.1, 0.5, 0.9: variance 0.32 / 3.
        assert!((a.occlusion_variance() - 0.32 / 3.0).abs() < 1e-3);
    }

    #[test]
    fn fewer_distinct_points_than_k() {
        let pts = vec![[0.5, 0.5]; 10];
        let c = kmeans(&pts, 4, 1);
        assert_eq!(c.centres.len(), 1);
        assert_eq!(c.occlusion_variance(), 0.0);
    }
}
