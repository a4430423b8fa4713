//! Rendering planned windows into their frames, on the calling thread or in parallel.

use super::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The slots a window's frame goes to: rendered into the first, copied into the others
/// (repeated requested times).
pub(super) struct Targets<'a, C> {
    pub(super) first: &'a mut [C],
    pub(super) copies: Vec<&'a mut [C]>,
    /// The slot may hold anything (memory the caller owns): cleared just before its frame is
    /// rendered, on the thread rendering it, while the frame is in cache.
    pub(super) clear: bool,
}

impl<C: Cell> Targets<'_, C> {
    /// `prefault`: write one zero per 4 KiB page of the (calloc-zeroed, untouched) slot before
    /// rendering. With several rendering threads, a first read (`+= 1`) maps the shared zero
    /// page and the write after it copies the page and shoots down every thread's TLB entry;
    /// writing first maps each page once, without the shootdown (and one write per page, not
    /// a memset, leaves the zeroing to the kernel's fault alone). Alone, reading lazily
    /// touches fewer pages; and a window with fewer events than its frame has pages is not
    /// prefaulted either, since most of its pages would otherwise never be touched (sparse
    /// frames keep their untouched pages out of memory).
    pub(super) fn render(self, renderer: &mut Renderer, selection: &Selection<'_>, prefault: bool) {
        self.render_with(|| selection.count(), prefault, |out| renderer.render(selection, out));
    }

    /// [`Targets::render`] by `render`, for a window of `count()` events.
    pub(super) fn render_with(self, count: impl FnOnce() -> usize, prefault: bool, render: impl FnOnce(&mut [C])) {
        let page = PAGE_BYTES / std::mem::size_of::<C>();
        if self.clear {
            self.first.fill(C::default());
        } else if prefault && count() >= self.first.len() / page {
            self.first.iter_mut().step_by(page).for_each(|value| *value = C::default());
        }
        render(self.first);
        for copy in self.copies {
            copy.copy_from_slice(self.first);
        }
    }
}

/// Partitions and renders on the calling thread, each frame straight from its tick.
pub(super) fn render_here<'a, C: Cell>(
    partitioner: &mut Partitioner,
    events: &impl EventSource,
    mut renderer: Renderer,
    mut targets_of: impl FnMut(&Tick<'_>) -> Option<Targets<'a, C>>,
) -> Result<(), InputError> {
    feed(partitioner, events, |tick| {
        if let Some(targets) = targets_of(tick) {
            targets.render(&mut renderer, &tick.selection, false);
        }
    })
}

/// A window for a worker: its slots, and what a [`Cursor`] needs to find its events.
pub(super) struct Job<'a, C> {
    pub(super) targets: Targets<'a, C>,
    pub(super) t_end: i64,
    pub(super) lookback: Vec<i64>,
}

impl<C: Cell> Job<'_, C> {
    pub(super) fn render<S: EventSource>(self, renderer: &mut Renderer, finder: &mut Finder<'_, S>) {
        finder.render(renderer, self.targets, (&self.lookback, self.t_end), true);
        GRIDS.give(self.lookback);
    }
}

/// Renders planned windows on `threads` rayon threads (one: on the calling thread): the
/// windows in a few contiguous runs per thread, each run with a finder placed at its first
/// window. The calling thread waits, asking between waits whether to stop
/// ([`crate::interrupt`]); the renderers then stop at their next window.
pub(super) fn render_planned<C: Cell>(
    jobs: Vec<(Targets<'_, C>, &Planned)>,
    renderer: Renderer,
    threads: usize,
    grouping: &Grouping,
    events: &impl EventSource,
) -> Result<(), FramesError> {
    let stop = AtomicBool::new(false);
    let render_run = |jobs: Vec<(Targets<'_, C>, &Planned)>, prefault: bool| {
        let Some(&(_, first)) = jobs.first() else { return };
        let (mut renderer, mut lookback) = (renderer.clone(), Vec::new());
        let mut finder = grouping.finder(events, first.t_end);
        for (targets, window) in jobs {
            if stop.load(Ordering::Relaxed) || crate::interrupt::requested() {
                stop.store(true, Ordering::Relaxed);
                return;
            }
            window.lookback_into(&mut lookback);
            finder.render(&mut renderer, targets, (&lookback, window.t_end), prefault);
        }
    };
    let asked = if threads == 1 {
        render_run(jobs, false);
        false
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|error| FramesError::Threads { threads, reason: error.to_string() })?;
        // Several runs per thread, so that one thread's heavy stretch is shared out.
        let run = jobs.len().div_ceil(4 * threads).max(1);
        let (done, finished) = std::sync::mpsc::channel();
        pool.in_place_scope(|scope| {
            // Moved in: a panic drops the sender, which ends the wait as well.
            scope.spawn(move |_| {
                jobs.into_par_iter().chunks(run).for_each(|jobs| render_run(jobs, true));
                let _ = done.send(());
            });
            crate::interrupt::wait(&finished, &stop)
        })
    };
    match asked || stop.into_inner() {
        true => Err(InputError::Interrupted.into()),
        false => Ok(()),
    }
}

/// Runs the clock on the calling thread (`partitioner` is clock-only) and renders each window
/// from `index` on `threads - 1` workers, each with its own cursor and a short queue of
/// windows in time order; a window whose workers are all behind is rendered here.
pub(super) fn render_parallel<'a, C: Cell>(
    partitioner: &mut Partitioner,
    events: &impl EventSource,
    mut renderer: Renderer,
    threads: usize,
    grouping: &Grouping,
    mut targets_of: impl FnMut(&Tick<'_>) -> Option<Targets<'a, C>>,
) -> Result<(), FramesError> {
    let workers = threads.saturating_sub(1).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|error| FramesError::Threads { threads, reason: error.to_string() })?;
    pool.in_place_scope(|scope| {
        let queues: Vec<SyncSender<Job<'a, C>>> = (0..workers)
            .map(|_| {
                let (queue, jobs) = sync_channel::<Job<'a, C>>(QUEUED);
                let mut renderer = renderer.clone();
                scope.spawn(move |_| {
                    let mut finder = grouping.finder(events, i64::MIN);
                    for job in jobs {
                        job.render(&mut renderer, &mut finder);
                    }
                });
                queue
            })
            .collect();
        let mut here = grouping.finder(events, i64::MIN);
        let mut turn = 0;
        let fed = feed(partitioner, events, |tick| {
            let Some(targets) = targets_of(tick) else { return };
            let mut lookback = GRIDS.take(tick.lookback.len());
            lookback.extend_from_slice(tick.lookback);
            let mut job = Job { targets, t_end: tick.t_end, lookback };
            // Round robin over the workers with room in their queue.
            for k in 0..workers {
                let worker = (turn + k) % workers;
                match queues[worker].try_send(job) {
                    Ok(()) => {
                        turn = worker + 1;
                        return;
                    }
                    Err(TrySendError::Full(back) | TrySendError::Disconnected(back)) => job = back,
                }
            }
            job.render(&mut renderer, &mut here);
        });
        // Dropping the queues ends the workers' loops once they have rendered everything.
        drop(queues);
        fed
    })?;
    Ok(())
}
