//! A thread-safe LRU cache of decoded bricks with a byte budget, counting hits, misses and bytes
//! decoded, so that tests and benches can assert how much I/O a sweep does.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use ndarray::Array3;

use crate::error::Result;
use crate::grid::{BrickGrid, BrickIndex};
use crate::halo::BrickSource;

/// Which brick: array name, level, brick index.
pub type BrickKey = (Arc<str>, usize, BrickIndex);

type Brick = Option<Arc<Array3<f32>>>;

/// Counters of a cache's traffic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    pub hits: u64,
    pub misses: u64,
    /// Bytes of voxels decoded by loads (misses).
    pub bytes_decoded: u64,
    pub evictions: u64,
    /// Bytes held now.
    pub bytes_held: u64,
}

struct Entry {
    brick: Brick,
    bytes: usize,
    tick: u64,
}

#[derive(Default)]
struct Inner {
    entries: HashMap<BrickKey, Entry>,
    by_age: BTreeMap<u64, BrickKey>,
    bytes: usize,
    tick: u64,
}

/// The cache. Loads happen outside the lock, so two threads missing the same brick at once may
/// both decode it (counted twice); the second insert wins.
pub struct BrickCache {
    budget: usize,
    inner: Mutex<Inner>,
    hits: AtomicU64,
    misses: AtomicU64,
    decoded: AtomicU64,
    evictions: AtomicU64,
}

fn brick_bytes(b: &Brick) -> usize {
    b.as_ref().map_or(0, |a| a.len() * 4) + 64
}

impl BrickCache {
    pub fn new(budget_bytes: usize) -> BrickCache {
        BrickCache {
            budget: budget_bytes,
            inner: Mutex::new(Inner::default()),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            decoded: AtomicU64::new(0),
            evictions: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The brick under `key`, loading it with `load` on a miss.
    pub fn get_or_load(
        &self,
        key: BrickKey,
        load: impl FnOnce() -> Result<Brick>,
    ) -> Result<Brick> {
        {
            let mut inner = self.lock();
            inner.tick += 1;
            let tick = inner.tick;
            if let Some(e) = inner.entries.get_mut(&key) {
                let old = std::mem::replace(&mut e.tick, tick);
                let brick = e.brick.clone();
                inner.by_age.remove(&old);
                inner.by_age.insert(tick, key);
                self.hits.fetch_add(1, Ordering::Relaxed);
                return Ok(brick);
            }
        }
        self.misses.fetch_add(1, Ordering::Relaxed);
        let brick = load()?;
        let bytes = brick_bytes(&brick);
        self.decoded.fetch_add(bytes as u64 - 64, Ordering::Relaxed);
        let mut inner = self.lock();
        inner.tick += 1;
        let tick = inner.tick;
        if let Some(old) = inner.entries.insert(
            key.clone(),
            Entry {
                brick: brick.clone(),
                bytes,
                tick,
            },
        ) {
            inner.by_age.remove(&old.tick);
            inner.bytes -= old.bytes;
        }
        inner.by_age.insert(tick, key);
        inner.bytes += bytes;
        while inner.bytes > self.budget && inner.by_age.len() > 1 {
            let (_, oldest) = inner.by_age.pop_first().expect("non-empty");
            if let Some(e) = inner.entries.remove(&oldest) {
                inner.bytes -= e.bytes;
                self.evictions.fetch_add(1, Ordering::Relaxed);
            }
        }
        Ok(brick)
    }

    pub fn stats(&self) -> CacheStats {
        CacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            bytes_decoded: self.decoded.load(Ordering::Relaxed),
            evictions: self.evictions.load(Ordering::Relaxed),
            bytes_held: self.lock().bytes as u64,
        }
    }
}

/// A brick source read through a cache.
pub struct CachedSource<'a, S: BrickSource> {
    pub source: &'a S,
    pub cache: &'a BrickCache,
    pub array: Arc<str>,
    pub level: usize,
}

impl<S: BrickSource> BrickSource for CachedSource<'_, S> {
    fn brick(&self, grid: &BrickGrid, b: BrickIndex) -> Result<Brick> {
        self.cache
            .get_or_load((self.array.clone(), self.level, b), || {
                self.source.brick(grid, b)
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::halo::{brick_with_halo, Boundary, InMemoryVolume};

    #[test]
    fn evicts_least_recently_used_within_budget() {
        let cache = BrickCache::new(3 * (8 * 4 + 64));
        let key = |i| (Arc::<str>::from("a"), 0, [i, 0, 0]);
        let load = || Ok(Some(Arc::new(Array3::<f32>::zeros([2, 2, 2]))));
        for i in 0..3 {
            cache.get_or_load(key(i), load).unwrap();
        }
        cache.get_or_load(key(0), load).unwrap(); // 0 is now the most recent
        cache.get_or_load(key(3), load).unwrap(); // evicts 1
        let s = cache.stats();
        assert_eq!((s.hits, s.misses, s.evictions), (1, 4, 1));
        cache.get_or_load(key(0), load).unwrap();
        cache.get_or_load(key(1), load).unwrap();
        assert_eq!(cache.stats().misses, 5, "1 was evicted, 0 was kept");
    }

    #[test]
    fn halo_sweep_reads_each_brick_once_with_enough_budget() {
        let shape = [40, 40, 40];
        let volume = InMemoryVolume {
            volume: Array3::from_shape_fn(shape, |(x, y, z)| (x + y + z) as f32),
        };
        let grid = BrickGrid::new(shape, 16);
        let cache = BrickCache::new(64 << 20);
        let source = CachedSource {
            source: &volume,
            cache: &cache,
            array: "amplitude".into(),
            level: 0,
        };
        for b in grid.all_bricks() {
            brick_with_halo(&source, &grid, b, 5, Boundary::Mirror).unwrap();
        }
        assert_eq!(
            cache.stats().misses as usize,
            grid.brick_count(),
            "each stored brick decoded once"
        );
    }
}
