//! Buffers of dropped windows and partitioners, kept for the next ones.
//!
//! An owned window copies its selected events (24 bytes each) and its grids. Windows are made
//! and dropped at a steady pace, and the allocator hands large freed blocks back to the kernel,
//! so without recycling every copy lands in fresh memory: a page fault per 4 KiB, costlier than
//! the copy itself. A few kept buffers (bounded in number and size) make the copies warm.
//! Likewise a partitioner's event buffers ([`Spare`]): recordings are partitioned one after
//! another, each by a new partitioner that would otherwise fill its buffers page by page.

use std::sync::{Mutex, Once};

/// What every pool and spare can say and do, so that one registry reaches them all.
trait Kept: Sync {
    /// Bytes kept now.
    fn bytes(&self) -> usize;
    /// Frees what is kept; returns the bytes freed.
    fn release(&self) -> usize;
}

/// Every pool or spare that has kept something, registered on its first keep.
static KEEPERS: Mutex<Vec<&'static dyn Kept>> = Mutex::new(Vec::new());

fn register(once: &Once, keeper: &'static dyn Kept) {
    once.call_once(|| KEEPERS.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).push(keeper));
}

fn keepers() -> Vec<&'static dyn Kept> {
    KEEPERS.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).clone()
}

/// Frees every buffer astw keeps for reuse (a few bounded buffers per pool of window and
/// selection buffers, and one dropped partitioner's buffers, bounded: `KEPT`, `KEPT_BYTES`
/// and `SPARE_BYTES` in this module); returns the bytes freed. Streams running meanwhile are unaffected: they
/// allocate afresh where a kept buffer would have served.
///
/// ```
/// assert_eq!(astw_core::release_memory(), 0);
/// assert_eq!(astw_core::pooled_bytes(), 0);
/// ```
pub fn release_memory() -> usize {
    keepers().into_iter().map(|keeper| keeper.release()).sum()
}

/// Bytes astw keeps for reuse now (see [`release_memory`]).
pub fn pooled_bytes() -> usize {
    keepers().into_iter().map(|keeper| keeper.bytes()).sum()
}

/// Allocations up to this size are not tried first: they are made anyway, and a stream's
/// small calls would pay a map and an unmap each.
const TRIED_ABOVE: usize = 256 << 20;

/// Outputs up to this size are not tried first (see [`has_room_for_output`]).
const OUTPUT_TRIED_ABOVE: usize = 1 << 20;

/// Whether `items` of `item_bytes` each could be allocated: reserving their address space
/// (not touching it) fails when the kernel would not grant them, where the allocation itself
/// would abort the process, after the work that made them.
pub(crate) fn can_allocate(items: usize, item_bytes: usize) -> bool {
    fits(items, item_bytes, TRIED_ABOVE)
}

/// Whether an output of `items` of `item_bytes` each (a window's indices or records) could
/// be made: tried above [`OUTPUT_TRIED_ABOVE`], where a window's own work is far dearer than
/// the map and unmap.
pub(crate) fn has_room_for_output(items: usize, item_bytes: usize) -> bool {
    fits(items, item_bytes, OUTPUT_TRIED_ABOVE)
}

/// Whether `bytes` of address space are free now, tried whatever their size: reserved and
/// given back at once, never touched.
pub(crate) fn has_room(bytes: usize) -> bool {
    bytes <= isize::MAX as usize && Vec::<u8>::new().try_reserve_exact(bytes).is_ok()
}

/// A vector of `len` copies of `value`, or `None` if it cannot be allocated (where `vec!`
/// would abort the process).
pub(crate) fn filled<T: Clone>(len: usize, value: T) -> Option<Vec<T>> {
    let mut items = Vec::new();
    items.try_reserve_exact(len).ok()?;
    items.resize(len, value);
    Some(items)
}

/// A vector of `len` zeros (`T::default()`), or `None` if it cannot be allocated. For numbers
/// and `bool` its pages are the kernel's zeroed ones, each paid for when first written: state
/// indexed by pixel or patch costs what the stream touches, not what the sensor holds.
pub(crate) fn zeroed<T: Clone + Default>(len: usize) -> Option<Vec<T>> {
    let bytes = len.checked_mul(std::mem::size_of::<T>())?;
    has_room(bytes).then(|| vec![T::default(); len])
}

/// `items` of `item_bytes` each: assumed to fit up to `tried_above` bytes, tried above.
fn fits(items: usize, item_bytes: usize, tried_above: usize) -> bool {
    items.checked_mul(item_bytes).is_some_and(|bytes| bytes <= tried_above || has_room(bytes))
}

/// Buffers kept per pool.
const KEPT: usize = 8;
/// Bytes kept per pool, all buffers together (a larger buffer is freed, not kept).
const KEPT_BYTES: usize = 64 << 20;

pub(crate) struct Pool<T> {
    buffers: Mutex<Vec<Vec<T>>>,
    registered: Once,
}

impl<T: Send> Kept for Pool<T> {
    fn bytes(&self) -> usize {
        self.lock().iter().map(|kept| kept.capacity() * std::mem::size_of::<T>()).sum()
    }
    fn release(&self) -> usize {
        let freed = std::mem::take(&mut *self.lock());
        freed.iter().map(|kept| kept.capacity() * std::mem::size_of::<T>()).sum()
    }
}

impl<T: Send> Pool<T> {
    pub(crate) const fn new() -> Self {
        Pool { buffers: Mutex::new(Vec::new()), registered: Once::new() }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Vec<T>>> {
        // A panic elsewhere while holding the lock leaves only whole buffers behind.
        self.buffers.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The smallest kept buffer with room for `capacity` items, as it was given.
    fn take_kept(&self, capacity: usize) -> Option<Vec<T>> {
        let mut buffers = self.lock();
        let fit =
            (0..buffers.len()).filter(|&i| buffers[i].capacity() >= capacity).min_by_key(|&i| buffers[i].capacity());
        fit.map(|i| buffers.swap_remove(i))
    }

    /// An empty vector with room for `capacity` items: the smallest kept buffer that fits, or
    /// a new one.
    pub(crate) fn take(&self, capacity: usize) -> Vec<T> {
        let mut buffer = self.take_kept(capacity).unwrap_or_else(|| Vec::with_capacity(capacity));
        buffer.clear();
        buffer
    }

    /// The smallest kept buffer with room for `capacity` items with the items it held, for a
    /// caller that overwrites them (a counting sort's output: zeroing a whole recording's
    /// buffer first would be a memset pass as long as the sort's own scatter); or a new one.
    pub(crate) fn take_as_given(&self, capacity: usize) -> Vec<T> {
        self.take_kept(capacity).unwrap_or_else(|| Vec::with_capacity(capacity))
    }

    /// The largest kept buffer with the items it held (for a caller that overwrites them and
    /// cannot tell how much it will need), or an empty one.
    pub(crate) fn take_largest(&self) -> Vec<T> {
        let mut buffers = self.lock();
        let largest = (0..buffers.len()).max_by_key(|&i| buffers[i].capacity());
        largest.map(|i| buffers.swap_remove(i)).unwrap_or_default()
    }

    /// Keeps `buffer` (and what it holds, for [`Pool::take_as_given`]) for a later take; when the
    /// pool is full, the smallest buffer (this one or a kept one) is freed.
    pub(crate) fn give(&'static self, buffer: Vec<T>) {
        let bytes = buffer.capacity() * std::mem::size_of::<T>();
        if bytes == 0 || bytes > KEPT_BYTES {
            return;
        }
        register(&self.registered, self);
        let mut buffers = self.lock();
        let kept = |buffers: &Vec<Vec<T>>| {
            buffers.iter().map(|kept| kept.capacity() * std::mem::size_of::<T>()).sum::<usize>()
        };
        // Make room by freeing the smallest kept buffers, as long as they are smaller than this one.
        while buffers.len() == KEPT || kept(&buffers) + bytes > KEPT_BYTES {
            let Some(smallest) = (0..buffers.len()).min_by_key(|&i| buffers[i].capacity()) else { break };
            if buffers[smallest].capacity() >= buffer.capacity() {
                return;
            }
            buffers.swap_remove(smallest);
        }
        buffers.push(buffer);
    }
}

/// Bytes a [`Spare`] keeps at most.
const SPARE_BYTES: usize = 256 << 20;

/// One dropped value's buffers, kept whole for the next value of its kind.
pub(crate) struct Spare<T> {
    kept: Mutex<Option<(T, usize)>>,
    registered: Once,
}

impl<T: Send> Kept for Spare<T> {
    fn bytes(&self) -> usize {
        self.lock().as_ref().map_or(0, |(_, bytes)| *bytes)
    }
    fn release(&self) -> usize {
        self.lock().take().map_or(0, |(_, bytes)| bytes)
    }
}

impl<T: Send> Spare<T> {
    pub(crate) const fn new() -> Self {
        Spare { kept: Mutex::new(None), registered: Once::new() }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Option<(T, usize)>> {
        self.kept.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The kept value, if any (a second taker meanwhile gets `None` and starts afresh).
    pub(crate) fn take(&self) -> Option<T> {
        self.lock().take().map(|(value, _)| value)
    }

    /// Keeps `value`, whose buffers take `bytes`, in place of the kept one, unless it is
    /// larger than the budget: then it is freed, and whatever was kept stays.
    pub(crate) fn give(&'static self, value: T, bytes: usize) {
        if bytes <= SPARE_BYTES {
            register(&self.registered, self);
            *self.lock() = Some((value, bytes));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn takes_the_smallest_buffer_that_fits() {
        static POOL: Pool<u64> = Pool::new();
        let pool = &POOL;
        pool.give(Vec::with_capacity(100));
        pool.give(Vec::with_capacity(1000));
        let mut buffer = pool.take(50);
        assert!(buffer.is_empty() && (100..1000).contains(&buffer.capacity()));
        buffer.push(7);
        pool.give(buffer);
        assert!(pool.take(10).is_empty());
        assert!(pool.take(5000).capacity() >= 5000);
    }

    #[test]
    fn take_as_given_keeps_the_items_a_kept_buffer_held() {
        static POOL: Pool<u64> = Pool::new();
        let pool = &POOL;
        pool.give(vec![7; 100]);
        assert_eq!(pool.take_as_given(40), vec![7; 100]);
        let mut kept = Vec::with_capacity(200);
        kept.resize(100, 7);
        pool.give(kept);
        let longer = pool.take_as_given(120);
        assert_eq!((longer.len(), longer.capacity()), (100, 200));
        assert!(pool.take_as_given(3).is_empty(), "nothing kept: a new buffer");
        pool.give(longer);
        assert!(pool.take(1).is_empty(), "take empties what take_as_given keeps");
    }

    #[test]
    fn spare_keeps_one_value_within_budget() {
        static SPARE: Spare<Vec<u8>> = Spare::new();
        let spare = &SPARE;
        spare.give(vec![1], 1);
        spare.give(vec![2; 4], SPARE_BYTES + 1);
        assert_eq!(spare.take(), Some(vec![1]));
        assert_eq!(spare.take(), None);
        spare.give(vec![3], 1);
        spare.give(vec![4], 1);
        assert_eq!(spare.take(), Some(vec![4]));
    }

    #[test]
    fn stays_bounded() {
        static POOL: Pool<u8> = Pool::new();
        let pool = &POOL;
        for size in 1..=3 * KEPT {
            pool.give(Vec::with_capacity(size * 10));
        }
        pool.give(Vec::with_capacity(KEPT_BYTES + 1));
        {
            let kept = pool.lock();
            assert_eq!(kept.len(), KEPT);
            assert!(kept.iter().all(|buffer| buffer.capacity() >= 2 * KEPT * 10));
        }
        // Three quarters of the byte budget: the small buffers make way, and the next big one
        // does not fit beside it.
        pool.give(Vec::with_capacity(KEPT_BYTES / 4 * 3));
        pool.give(Vec::with_capacity(KEPT_BYTES / 2));
        let kept = pool.lock();
        assert!(kept.iter().map(|buffer| buffer.capacity()).sum::<usize>() <= KEPT_BYTES);
        assert!(kept.iter().any(|buffer| buffer.capacity() == KEPT_BYTES / 4 * 3));
    }

    #[test]
    fn release_frees_what_every_keeper_holds() {
        static KEPT_HERE: Pool<u64> = Pool::new();
        static SPARE_HERE: Spare<Vec<u8>> = Spare::new();
        KEPT_HERE.give(Vec::with_capacity(1000));
        SPARE_HERE.give(vec![0; 10], 10);
        assert!(pooled_bytes() >= 8000 + 10);
        assert!(release_memory() >= 8000 + 10);
        assert_eq!((KEPT_HERE.bytes(), SPARE_HERE.bytes()), (0, 0));
        assert!(KEPT_HERE.take_as_given(1).capacity() < 1000, "nothing kept after a release");
        assert_eq!(SPARE_HERE.take(), None);
    }
}
