//! The GPU brick pool's bookkeeping on the host, with no device in it: a fixed number of
//! slots (what `--vram` holds), the page table the shader reads (per volume and brick of every
//! level the frame's LOD cut draws: a slot, [`MISSING`] or [`EMPTY`]), and least-recently-used
//! replacement by the pass in which the shader last read each resident brick.
//!
//! [`Pool::place`] finds slots for the bricks the rays asked for: free slots first, then the
//! slot read longest ago, never one read in the pass that asked (the waiting rays may need it
//! for the very sample they wait at) nor one placed in the same round. [`Pool::room`] says how
//! many that leaves, so that the renderer can give a pass fewer rays when it wants more.

/// Page entry of a brick not in the pool.
pub const MISSING: u32 = u32::MAX;
/// Page entry of a brick with no valid voxel (not stored): it needs no slot.
pub const EMPTY: u32 = u32::MAX - 1;

/// Slots, the page table, and when each resident brick was last read.
#[derive(Debug)]
pub struct Pool {
    /// The page table: per entry (volume-major, then the brick's C-order index).
    pub page: Vec<u32>,
    /// The entry each slot holds.
    owner: Vec<Option<usize>>,
    /// The pass each slot was last read in (or filled in).
    last_used: Vec<u32>,
    free: Vec<usize>,
}

impl Pool {
    /// `slots` slots for a page table of `entries` entries, all missing.
    pub fn new(slots: usize, entries: usize) -> Pool {
        Pool {
            page: vec![MISSING; entries],
            owner: vec![None; slots],
            last_used: vec![0; slots],
            // Popped from the end: slot 0 first.
            free: (0..slots).rev().collect(),
        }
    }

    pub fn slots(&self) -> usize {
        self.owner.len()
    }

    /// Takes the shader's record of the pass in which each entry was last read.
    pub fn note_usage(&mut self, usage: &[u32]) {
        for (slot, owner) in self.owner.iter().enumerate() {
            if let Some(e) = owner {
                self.last_used[slot] = self.last_used[slot].max(usage[*e]);
            }
        }
    }

    /// Slots free, or resident but not read in pass `pass` or later: what a round after that
    /// pass may fill.
    pub fn room(&self, pass: u32) -> usize {
        self.free.len()
            + (0..self.slots())
                .filter(|&s| self.owner[s].is_some() && self.last_used[s] < pass)
                .count()
    }

    /// Slots for as many of `wanted` (missing entries, in order) as the pool takes after pass
    /// `pass` ([`Pool::room`]): (entry, slot) pairs, their page entries set. Evicted entries
    /// become missing again.
    pub fn place(&mut self, wanted: &[usize], pass: u32) -> Vec<(usize, usize)> {
        let mut placed = Vec::new();
        // Resident slots not read in `pass`, by age, oldest first (ties: the lower slot).
        let mut by_age: Vec<usize> = (0..self.slots())
            .filter(|&s| self.owner[s].is_some() && self.last_used[s] < pass)
            .collect();
        by_age.sort_by_key(|&s| (self.last_used[s], s));
        let mut victims = by_age.into_iter();
        for &entry in wanted {
            debug_assert_eq!(self.page[entry], MISSING);
            // The victims were resident before this round: what it places is never among them.
            let slot = match self.free.pop() {
                Some(s) => s,
                None => match victims.next() {
                    Some(s) => {
                        if let Some(old) = self.owner[s].take() {
                            self.page[old] = MISSING;
                        }
                        s
                    }
                    None => break,
                },
            };
            self.owner[slot] = Some(entry);
            self.last_used[slot] = pass;
            self.page[entry] = slot as u32;
            placed.push((entry, slot));
        }
        placed
    }

    /// Marks a placed entry empty (the store holds no brick there) and frees its slot.
    pub fn set_empty(&mut self, entry: usize, slot: usize) {
        self.owner[slot] = None;
        self.free.push(slot);
        self.page[entry] = EMPTY;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_slots_first_then_the_least_recently_read() {
        let mut p = Pool::new(3, 10);
        assert_eq!(p.place(&[4, 5, 6], 1), vec![(4, 0), (5, 1), (6, 2)]);
        // Pass 2 read entries 4 and 6, not 5.
        let mut usage = vec![0; 10];
        usage[4] = 2;
        usage[6] = 2;
        p.note_usage(&usage);
        assert_eq!(p.place(&[7], 3), vec![(7, 1)]);
        assert_eq!(p.page[5], MISSING);
        assert_eq!(p.page[7], 1);
        // Ties between 4 and 6 (both pass 2) go to the lower slot; 7 (pass 3) stays.
        assert_eq!(p.place(&[8, 9], 4), vec![(8, 0), (9, 2)]);
        assert_eq!((p.page[4], p.page[6], p.page[7]), (MISSING, MISSING, 1));
    }

    #[test]
    fn a_round_never_evicts_what_it_placed_nor_what_its_pass_read() {
        let mut p = Pool::new(2, 10);
        assert_eq!(p.place(&[1, 2, 3], 1), vec![(1, 0), (2, 1)]);
        assert_eq!(p.page[3], MISSING);
        assert_eq!(p.room(2), 2);
        // Pass 2 read entry 2: only entry 1's slot may go.
        let mut usage = vec![0; 10];
        usage[2] = 2;
        p.note_usage(&usage);
        assert_eq!(p.room(2), 1);
        assert_eq!(p.place(&[3, 4], 2), vec![(3, 0)]);
        assert_eq!((p.page[1], p.page[2], p.page[4]), (MISSING, 1, MISSING));
    }

    #[test]
    fn empty_bricks_give_their_slot_back() {
        let mut p = Pool::new(1, 4);
        let placed = p.place(&[2], 1);
        p.set_empty(2, placed[0].1);
        assert_eq!(p.page[2], EMPTY);
        assert_eq!(p.place(&[3], 1), vec![(3, 0)]);
    }
}
