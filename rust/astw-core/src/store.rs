//! The event log: every buffered event in stream order, in shared append-only blocks.
//!
//! Windows handed to the caller keep `Arc`s of the blocks they select from, so their
//! `indices`/`events` can be materialized later, after the partitioner has moved on and
//! dropped those blocks from its own buffer. A block is appended to in place only while no
//! window shares it (`Arc::get_mut`), so what a window sees never changes.

use std::sync::Arc;

#[cfg(test)]
use crate::EventsView;
use crate::{EventSource, Grid};

/// Events per block: large enough that block bookkeeping is noise, small enough that the
/// buffer's bound (whole blocks are dropped) stays close to the events the clock still needs.
pub const BLOCK_CAPACITY: usize = 1 << 15;

/// "No event": the end of a patch's chain.
pub const NONE: u64 = u64::MAX;

/// Consecutive events of the stream, column by column.
#[derive(Debug, Default)]
pub struct Block {
    /// Global index (position in the stream) of the block's first event.
    pub base: u64,
    pub x: Vec<u16>,
    pub y: Vec<u16>,
    pub t: Vec<i64>,
    pub p: Vec<u8>,
    pub patch: Vec<u32>,
    /// Global index of the previous event of the same patch (or [`NONE`]): each patch's events
    /// form a backward chain, so retrieval walks only a patch's own recent events.
    pub previous_in_patch: Vec<u64>,
}

impl Block {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// One past the global index of the block's last event.
    pub fn end(&self) -> u64 {
        self.base + self.len() as u64
    }
}

/// Position of the block holding `global` among `blocks` (sorted, contiguous).
#[inline]
pub fn block_of(blocks: &[Arc<Block>], global: u64) -> usize {
    blocks.partition_point(|block| block.end() <= global)
}

/// The buffered events of a stream.
#[derive(Debug)]
pub struct EventLog {
    blocks: Vec<Arc<Block>>,
    /// Events ever appended: the global index the next event gets.
    total: u64,
    /// Newest event of each patch, the head of its chain.
    newest_in_patch: Vec<u64>,
}

impl EventLog {
    pub fn new(patches: usize) -> Self {
        EventLog { blocks: Vec::new(), total: 0, newest_in_patch: vec![NONE; patches] }
    }

    pub fn blocks(&self) -> &[Arc<Block>] {
        &self.blocks
    }

    pub fn total(&self) -> u64 {
        self.total
    }

    /// Events still held (whole blocks; see [`BLOCK_CAPACITY`]).
    pub fn held(&self) -> u64 {
        self.total - self.blocks.first().map_or(self.total, |block| block.base)
    }

    /// Appends a checked chunk in stream order.
    pub fn append(&mut self, events: &impl EventSource, grid: &Grid) {
        let mut next = 0;
        while next < events.len() {
            let block = writable_tail(&mut self.blocks, self.total, events.len() - next);
            let take = (BLOCK_CAPACITY - block.len()).min(events.len() - next);
            let range = next..next + take;
            block.x.extend(range.clone().map(|i| events.x(i)));
            block.y.extend(range.clone().map(|i| events.y(i)));
            block.t.extend(range.clone().map(|i| events.t(i)));
            block.p.extend(range.map(|i| u8::from(events.p(i) > 0)));
            let start = block.patch.len();
            let coordinates = block.x[start..].iter().zip(&block.y[start..]);
            block.patch.extend(coordinates.map(|(&x, &y)| grid.patch_of(x, y)));
            // Link each event to the previous one of its patch (the chains retrieval walks).
            for (offset, &patch) in block.patch[start..].iter().enumerate() {
                let newest = &mut self.newest_in_patch[patch as usize];
                block.previous_in_patch.push(*newest);
                *newest = self.total + offset as u64;
            }
            self.total += take as u64;
            next += take;
        }
    }

    /// Calls `visit(global, block, offset)` for the events from global index `from` on while
    /// their timestamp is below `limit`; returns the index of the first event not visited.
    pub fn scan_below(&self, from: u64, limit: i64, mut visit: impl FnMut(u64, &Block, usize)) -> u64 {
        let mut global = from;
        for block in &self.blocks[block_of(&self.blocks, from)..] {
            let start = (global - block.base) as usize;
            for offset in start..block.len() {
                if block.t[offset] >= limit {
                    return global;
                }
                visit(global, block, offset);
                global += 1;
            }
        }
        global
    }

    /// Global index of the first held event with `t >= value` (`total` if none).
    pub fn lower_bound(&self, value: i64) -> u64 {
        let position = self.blocks.partition_point(|block| block.t.last().is_some_and(|&t| t < value));
        match self.blocks.get(position) {
            Some(block) => block.base + block.t.partition_point(|&t| t < value) as u64,
            None => self.total,
        }
    }

    /// Forgets whole blocks whose events all precede global index `keep`.
    pub fn drop_before(&mut self, keep: u64) {
        let drop = self.blocks.partition_point(|block| block.end() <= keep);
        self.blocks.drain(..drop);
    }
}

/// The tail block if it has room and no window shares it, else a fresh one starting at `total`.
fn writable_tail(blocks: &mut Vec<Arc<Block>>, total: u64, wanted: usize) -> &mut Block {
    let reusable = match blocks.last_mut() {
        Some(tail) => Arc::get_mut(tail).is_some_and(|block| block.len() < BLOCK_CAPACITY),
        None => false,
    };
    if !reusable {
        let capacity = wanted.min(BLOCK_CAPACITY);
        blocks.push(Arc::new(Block {
            base: total,
            x: Vec::with_capacity(capacity),
            y: Vec::with_capacity(capacity),
            t: Vec::with_capacity(capacity),
            p: Vec::with_capacity(capacity),
            patch: Vec::with_capacity(capacity),
            previous_in_patch: Vec::with_capacity(capacity),
        }));
    }
    let tail = blocks.last_mut().expect("a tail block was just ensured");
    Arc::get_mut(tail).expect("the tail block is unshared")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Config;

    #[test]
    fn chains_link_events_of_the_same_patch_across_blocks() {
        let grid = Grid::new(&Config::new(8, 4).unwrap());
        let mut log = EventLog::new(grid.patches());
        let n = BLOCK_CAPACITY + 10;
        let x: Vec<u16> = (0..n).map(|i| if i % 2 == 0 { 1 } else { 5 }).collect();
        let y = vec![0u16; n];
        let t: Vec<i64> = (0..n as i64).collect();
        let p = vec![1u8; n];
        log.append(&EventsView::from_slices(&x, &y, &t, &p), &grid);
        assert_eq!(log.blocks().len(), 2);
        assert_eq!(log.held(), n as u64);
        let last = log.blocks().last().unwrap();
        // The last event (odd index, patch 1) links back two places.
        assert_eq!(*last.previous_in_patch.last().unwrap(), n as u64 - 3);
        assert_eq!(log.lower_bound(BLOCK_CAPACITY as i64 + 3), BLOCK_CAPACITY as u64 + 3);
        assert_eq!(log.lower_bound(i64::MAX), n as u64);
        let mut seen = 0;
        let stop = log.scan_below(5, 20, |_, _, _| seen += 1);
        assert_eq!((stop, seen), (20, 15));
        log.drop_before(BLOCK_CAPACITY as u64 + 1);
        assert_eq!(log.held(), 10);
    }

    #[test]
    fn shared_tail_is_never_written() {
        let grid = Grid::new(&Config::new(8, 4).unwrap());
        let mut log = EventLog::new(grid.patches());
        let (x, y, t, p) = ([0u16], [0u16], [7i64], [1u8]);
        let one = EventsView::from_slices(&x, &y, &t, &p);
        log.append(&one, &grid);
        let shared = Arc::clone(&log.blocks()[0]);
        log.append(&one, &grid);
        assert_eq!(shared.len(), 1);
        assert_eq!(log.blocks().len(), 2);
        drop(shared);
        log.append(&one, &grid);
        assert_eq!(log.blocks().len(), 2, "an unshared tail is reused");
    }
}
