//! Retrieval: the events a window selects, found output-sensitively.
//!
//! Window k selects, per patch, the events with `T_k - L[patch] <= t < T_k`. Each patch's
//! events form a backward chain (newest first), so a patch costs one step per selected event
//! plus one to stop: a tick costs O(patches + selected), whatever the longest lookback holds.

use std::sync::Arc;

use crate::store::{block_of, Block, NONE};

/// Bytes of one event in the `EVENT_DTYPE` layout: x u16, y u16, t i64, p u8, packed, little-endian.
pub const EVENT_RECORD_SIZE: usize = 13;

/// What one window selects, over blocks that hold at least the global range `[lo, hi)`.
#[derive(Debug, Clone, Copy)]
pub struct Selection<'a> {
    pub(crate) blocks: &'a [Arc<Block>],
    /// Newest event with `t < t_end` of each patch, or [`NONE`].
    pub(crate) heads: &'a [u64],
    pub(crate) lookback: &'a [i64],
    pub(crate) t_end: i64,
    /// No selected event lies below global index `lo`; all lie below `hi`.
    pub(crate) lo: u64,
    pub(crate) hi: u64,
}

/// A [`Selection`] that owns its grids and shares the blocks it reads, so it outlives the tick.
#[derive(Debug, Clone)]
pub struct OwnedSelection {
    blocks: Vec<Arc<Block>>,
    heads: Vec<u64>,
    lookback: Vec<i64>,
    t_end: i64,
    lo: u64,
    hi: u64,
}

impl OwnedSelection {
    pub fn view(&self) -> Selection<'_> {
        Selection {
            blocks: &self.blocks,
            heads: &self.heads,
            lookback: &self.lookback,
            t_end: self.t_end,
            lo: self.lo,
            hi: self.hi,
        }
    }
}

impl<'a> Selection<'a> {
    /// Copies the grids and shares only the blocks holding `[lo, hi)`.
    pub fn to_owned(&self) -> OwnedSelection {
        let blocks = if self.lo < self.hi {
            let first = block_of(self.blocks, self.lo);
            let last = block_of(self.blocks, self.hi - 1);
            self.blocks[first..=last].to_vec()
        } else {
            Vec::new()
        };
        OwnedSelection {
            blocks,
            heads: self.heads.to_vec(),
            lookback: self.lookback.to_vec(),
            t_end: self.t_end,
            lo: self.lo,
            hi: self.hi,
        }
    }

    /// Calls `visit(patch, block, offset, global)` for every selected event, patch by patch in
    /// row-major order, each patch's events newest first.
    pub fn for_each(&self, mut visit: impl FnMut(usize, &Block, usize, u64)) {
        if self.lo >= self.hi {
            return;
        }
        let mut position = 0;
        for patch in 0..self.heads.len() {
            position = self.patch_events(patch, position, |block, offset, global| visit(patch, block, offset, global));
        }
    }

    /// Window start `T_k - L` of a patch.
    #[inline]
    pub fn since(&self, patch: usize) -> i64 {
        self.t_end - self.lookback[patch]
    }

    pub fn t_end(&self) -> i64 {
        self.t_end
    }

    pub fn lookback(&self) -> &'a [i64] {
        self.lookback
    }

    /// Walks one patch's selected events, newest first; `position` is a hint of the block to
    /// look in first, and the block of the last event visited is returned as the next hint.
    #[inline]
    pub fn patch_events(&self, patch: usize, mut position: usize, mut visit: impl FnMut(&Block, usize, u64)) -> usize {
        if self.lo >= self.hi {
            return position;
        }
        let since = self.since(patch);
        let mut global = self.heads[patch];
        while global != NONE && global >= self.lo {
            let hint = &self.blocks[position.min(self.blocks.len() - 1)];
            if global < hint.base || global >= hint.end() {
                position = block_of(self.blocks, global);
            }
            let block = &self.blocks[position];
            let offset = (global - block.base) as usize;
            if block.t[offset] < since {
                break;
            }
            visit(block, offset, global);
            global = block.previous_in_patch[offset];
        }
        position
    }

    /// Number of selected events.
    pub fn count(&self) -> usize {
        let mut count = 0;
        self.for_each(|_, _, _, _| count += 1);
        count
    }

    /// Global indices of the selected events, ascending. The chains give them patch by patch;
    /// a bitmap over `[lo, hi)` puts them in stream order without a comparison sort, in
    /// O(selected + (hi - lo) / 64).
    pub fn indices(&self) -> Vec<i64> {
        let span = self.hi.saturating_sub(self.lo) as usize;
        let mut bits = vec![0u64; span.div_ceil(64)];
        let mut count = 0;
        self.for_each(|_, _, _, global| {
            let bit = (global - self.lo) as usize;
            bits[bit / 64] |= 1 << (bit % 64);
            count += 1;
        });
        let mut indices = Vec::with_capacity(count);
        for (word_index, &word) in bits.iter().enumerate() {
            let mut word = word;
            while word != 0 {
                let bit = word.trailing_zeros() as u64;
                indices.push((self.lo + word_index as u64 * 64 + bit) as i64);
                word &= word - 1;
            }
        }
        indices
    }

    /// The selected events in stream order as packed `EVENT_DTYPE` records
    /// ([`EVENT_RECORD_SIZE`] bytes each), with their global indices.
    pub fn records(&self) -> (Vec<i64>, Vec<u8>) {
        let indices = self.indices();
        let mut records = Vec::with_capacity(indices.len() * EVENT_RECORD_SIZE);
        let mut position = 0;
        for &global in &indices {
            let global = global as u64;
            while self.blocks[position].end() <= global {
                position += 1;
            }
            let block = &self.blocks[position];
            let offset = (global - block.base) as usize;
            records.extend_from_slice(&block.x[offset].to_le_bytes());
            records.extend_from_slice(&block.y[offset].to_le_bytes());
            records.extend_from_slice(&block.t[offset].to_le_bytes());
            records.push(u8::from(block.p[offset] > 0));
        }
        (indices, records)
    }
}
