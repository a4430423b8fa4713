//! What a call will need, checked before it changes anything: room for the windows it
//! completes and for the buffer to grow by its events, where an allocation failing midway
//! would abort the process.

use super::Partitioner;
use crate::events::InputError;
use crate::recycle::{can_allocate, has_room};
use crate::window::Window;
use crate::Controller;

/// The room a growing buffer must find before it grows by half as much again.
const GROWTH_ROOM: usize = 128 << 20;

impl Partitioner {
    /// The fewest windows a call completing the ticks up to `t` emits: one per `dt_max` from
    /// the next tick on (`first`: the first event's time, if the clock has not started).
    pub(crate) fn fewest_windows_until(&self, t: i64, first: Option<i64>) -> usize {
        let latest_start = self.config.controller != Controller::Paper;
        let dt_first = if latest_start { self.config.dt_max } else { self.config.dt_min };
        let next = self.clock.map(|clock| clock.next).or_else(|| first.map(|first| first.saturating_add(dt_first)));
        match next {
            Some(next) if t >= next => {
                usize::try_from(t.saturating_sub(next) / self.config.dt_max).unwrap_or(usize::MAX).saturating_add(1)
            }
            _ => 0,
        }
    }

    /// The most windows a call completing the ticks up to `t` emits: one per `dt_min` from the
    /// next tick on, and with `controller = "events"` no more than one per `count` of the
    /// events held ahead of the clock and the chunk's `events`, plus one per `dt_max`.
    pub(crate) fn most_windows_until(&self, t: i64, first: Option<i64>, events: usize) -> usize {
        let dt_min = self.config.dt_min;
        let per_step = match self.earliest_next(first) {
            Some(next) if t >= next => {
                usize::try_from(t.saturating_sub(next) / dt_min).unwrap_or(usize::MAX).saturating_add(1)
            }
            _ => 0,
        };
        match self.config.controller {
            Controller::Events(count) => {
                let ahead = (self.log.total() - self.entered) as usize + events;
                let by_count = ahead / count.max(1) as usize + self.fewest_windows_until(t, first) + 1;
                per_step.min(by_count)
            }
            _ => per_step,
        }
    }

    /// Bytes of one [`Window`]: its lookback (i64) and density (f64) grids, and itself.
    pub(crate) fn window_bytes(&self) -> usize {
        16 * self.grid.patches() + std::mem::size_of::<Window>()
    }

    /// Refuses a call completing the windows up to `t` when their grids could not be
    /// allocated (see [`Partitioner::fewest_windows_until`]).
    pub(super) fn check_room_until(&self, t: i64, first: Option<i64>) -> Result<(), InputError> {
        let windows = self.fewest_windows_until(t, first);
        let window_bytes = self.window_bytes();
        match can_allocate(windows, window_bytes) {
            true => Ok(()),
            false => Err(InputError::TooManyWindows { windows, window_bytes }),
        }
    }

    /// Refuses `events` more when the process has no room for the buffer to grow by them
    /// (a memory or address-space limit), where an allocation failing as it grows would abort
    /// the process. The stream-ordered columns, which grow in large blocks, are grown now;
    /// the buckets' many small blocks are covered by trying the room (reserved and given back)
    /// each time the buffer, with the chunk, outgrows what was last found by half of
    /// [`GROWTH_ROOM`]: for that much again, or for the chunk's own need if larger. A refusal
    /// changes nothing but the columns' capacity.
    pub(crate) fn check_growth(&mut self, events: usize) -> Result<(), InputError> {
        let (held, per_event) = (usize::try_from(self.log.held()).unwrap_or(usize::MAX), self.log.bytes_per_event());
        let refused = || InputError::BufferGrowth { events, bytes: events.saturating_mul(per_event) };
        if !self.log.reserve(events) || !self.occupancy.as_mut().is_none_or(|occupancy| occupancy.reserve(events)) {
            return Err(refused());
        }
        let size = held.saturating_add(events).saturating_mul(per_event);
        if size <= self.room_until {
            return Ok(());
        }
        let bytes = GROWTH_ROOM.max(events.saturating_mul(per_event));
        if !has_room(bytes) {
            return Err(InputError::BufferGrowth { events, bytes });
        }
        self.room_until = size.saturating_add(GROWTH_ROOM / 2);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, EventsView};

    /// A push (or watermark) past a pause that would complete more windows than could be
    /// allocated is refused and changes nothing; the stream goes on from where it was.
    #[test]
    fn windows_too_many_to_allocate_are_refused_unchanged() {
        let config = Config { dt_min: 1_000, dt_max: 1_000, ..Config::new(640, 480).unwrap() };
        let mut partitioner = Partitioner::new(config, None).unwrap();
        let at = |t: i64| ([1u16], [2u16], [t], [1u8]);
        let (x, y, t, p) = at(0);
        assert!(partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap().is_empty());
        let (x, y, t, p) = at(1 << 50);
        let refused = partitioner.push(&EventsView::from_slices(&x, &y, &t, &p));
        let windows = ((1usize << 50) - 1_000) / 1_000 + 1;
        assert!(matches!(refused, Err(InputError::TooManyWindows { windows: w, .. }) if w == windows));
        assert!(matches!(partitioner.advance(1 << 50), Err(InputError::TooManyWindows { .. })));
        assert_eq!((partitioner.pushed(), partitioner.next_tick()), (1, Some(1_000)));
        let (x, y, t, p) = at(2_500);
        let windows = partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
        assert_eq!(windows.iter().map(|window| window.t_end).collect::<Vec<_>>(), vec![1_000, 2_000]);
    }

    /// A chunk the buffer has no room to grow by (here: more bytes than an address space
    /// holds) is refused before it changes anything; the stream goes on from where it was.
    #[test]
    fn a_chunk_the_buffer_cannot_grow_by_is_refused_unchanged() {
        let (x, y, p) = ([1u16, 3, 5], [2u16, 2, 4], [1u8, 0, 1]);
        let t = [0i64, 700, 2_500];
        let run = |refuse: bool| {
            let mut partitioner = Partitioner::with_threads(Config::new(64, 48).unwrap(), None, 2).unwrap();
            let mut windows = partitioner.push(&EventsView::from_slices(&x[..2], &y[..2], &t[..2], &p[..2])).unwrap();
            if refuse {
                let events = 1 << 60;
                let refused = partitioner.check_growth(events);
                assert!(matches!(refused, Err(InputError::BufferGrowth { events: e, .. }) if e == events));
                assert_eq!((partitioner.pushed(), partitioner.buffered()), (2, 2));
            }
            windows.extend(partitioner.push(&EventsView::from_slices(&x[2..], &y[2..], &t[2..], &p[2..])).unwrap());
            windows.extend(partitioner.flush().unwrap());
            let indices: Vec<_> = windows.iter().map(|window| window.try_indices().unwrap()).collect();
            assert_eq!(indices, windows.iter().map(Window::indices).collect::<Vec<_>>());
            (windows.iter().map(|window| window.t_end).collect::<Vec<_>>(), indices)
        };
        let (t_end, indices) = run(true);
        assert!(indices.iter().any(|indices| !indices.is_empty()));
        assert_eq!((t_end, indices), run(false));
    }
}
