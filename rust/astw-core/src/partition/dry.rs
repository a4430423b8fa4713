//! Dry runs: a call run on a copy of the partitioner that keeps the clock only, to learn what
//! the call would complete without changing anything. A bound of a window per `dt_min` is
//! loose across a pause (the windows of an empty stretch grow to `dt_max`), and a live camera
//! that saw nothing for a minute must not be refused for it.

use super::Partitioner;
use crate::occupancy::Occupancy;
use crate::window::Tick;
use crate::EventSource;

impl Partitioner {
    /// A copy that runs the clock only, from where this one is (no buckets; the events its
    /// counts still subtract, from `left` on): the same calls give it the same ticks. `None`
    /// if the copy of those events could not be allocated.
    fn clock_copy(&self) -> Option<Partitioner> {
        let oldest_read = self.left.min(self.entered).min(self.occupancy.as_ref().map_or(u64::MAX, Occupancy::next));
        Some(Partitioner {
            config: self.config.clone(),
            grid: self.grid.clone(),
            density: self.density.clone(),
            log: self.log.clock_copy(oldest_read)?,
            clock: self.clock,
            t0: self.t0,
            last_t: self.last_t,
            watermark: self.watermark,
            entered: self.entered,
            left: self.left,
            lookback: self.lookback.clone(),
            occupancy: self.occupancy.clone(),
            starting: self.starting,
            finished: self.finished,
            interrupted: self.interrupted,
            hold: self.hold,
            room_until: self.room_until,
            horizon: self.horizon,
            passed: self.passed,
        })
    }

    /// Runs a push of the checked `events` on a [`clock copy`], calling `visit` on each tick it
    /// completes: what it would complete, found without changing anything. False, and no tick
    /// visited, if the copy could not be made.
    ///
    /// [`clock copy`]: Partitioner::clock_copy
    pub(crate) fn dry_push(&self, events: &impl EventSource, visit: impl FnMut(&Tick<'_>)) -> bool {
        self.clock_copy().map(|mut copy| copy.accept(events, visit)).is_some()
    }

    /// [`Partitioner::dry_push`] for [`Partitioner::advance`] to `t` (no tick where it would
    /// be refused).
    pub(crate) fn dry_advance(&self, t: i64, visit: impl FnMut(&Tick<'_>)) -> bool {
        self.clock_copy().map(|mut copy| copy.advance_with(t, visit)).is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{config, Scene};
    use crate::{Config, Controller, EventsView};

    /// The scene with pauses of up to a minute between stretches of it.
    fn paused(scene: &Scene) -> Vec<i64> {
        let pauses = [0, 45_000, 0, 2_000_000, 60_000_000, 0, 300_000];
        let mut shift = 0;
        (0..scene.len())
            .map(|i| {
                if i > 0 && i % 400 == 0 {
                    shift += pauses[i / 400 % pauses.len()];
                }
                scene.t[i] + shift
            })
            .collect()
    }

    /// A clock-only copy counts exactly the windows a push or an advance completes, across
    /// pauses, for every controller and chunking (what lets a call past a long pause be taken
    /// when its bound of a window per `dt_min` could not be reserved).
    #[test]
    fn a_clock_copy_counts_the_windows_each_call_completes() {
        let scene = Scene::new(150_000, true);
        let t = paused(&scene);
        for controller in [Controller::Paper, Controller::Occupancy, Controller::Events(40)] {
            for chunk in [1, 13, 350] {
                let mut partitioner = Partitioner::new(Config { controller, ..config() }, None).unwrap();
                let mut calls = 0;
                for start in (0..scene.len()).step_by(chunk) {
                    let end = (start + chunk).min(scene.len());
                    let view = EventsView::from_slices(
                        &scene.x[start..end],
                        &scene.y[start..end],
                        &t[start..end],
                        &scene.p[start..end],
                    );
                    let mut counted = 0;
                    assert!(partitioner.dry_push(&view, |_| counted += 1));
                    assert_eq!(partitioner.push(&view).unwrap().len(), counted, "{controller:?}, chunk {chunk}");
                    calls += 1;
                    if calls % 5 == 0 && end < scene.len() {
                        // Up to the next event: through its pause, if one comes.
                        let watermark = t[end];
                        let mut counted = 0;
                        assert!(partitioner.dry_advance(watermark, |_| counted += 1));
                        assert_eq!(partitioner.advance(watermark).unwrap().len(), counted);
                    }
                }
                let (ticks, stream) = (partitioner.flush().unwrap().len(), partitioner.pushed());
                assert!(ticks > 0 && stream == scene.len() as u64);
            }
        }
    }

    /// A push after a pause of a day at 1 ms windows (a bound of 86 M windows, which cannot
    /// be reserved) is taken, and completes the windows of the pause, as advancing through
    /// it in steps does.
    #[test]
    fn a_push_after_a_day_long_pause_is_taken() {
        let config = Config { dt_max: 10_000_000, t_ref: 10_000_000, ..config() };
        let scene = Scene::new(100_000, false);
        let day = 86_400_000_000;
        let after = ([3u16], [4u16], [day], [1u8]);
        let mut stepped = Partitioner::new(config.clone(), None).unwrap();
        let mut direct = Partitioner::new(config, None).unwrap();
        let mut ends = (Vec::new(), Vec::new());
        for view in scene.chunks(0, 5_000) {
            ends.0.extend(stepped.push(&view).unwrap().iter().map(|w| w.t_end));
            ends.1.extend(direct.push(&view).unwrap().iter().map(|w| w.t_end));
        }
        for t in (0..day).step_by(3_600_000_000) {
            ends.0.extend(stepped.advance(t).unwrap().iter().map(|w| w.t_end));
        }
        let (x, y, t, p) = after;
        let last = EventsView::from_slices(&x, &y, &t, &p);
        assert!(direct.most_windows_until(day, None, 1) > 80_000_000);
        ends.0.extend(stepped.push(&last).unwrap().iter().map(|w| w.t_end));
        ends.1.extend(direct.push(&last).unwrap().iter().map(|w| w.t_end));
        assert_eq!(ends.0, ends.1);
        assert!(ends.1.len() > 8_640, "a window per 10 s of the day at least");
    }
}
