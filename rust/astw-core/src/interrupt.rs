//! Letting a long call stop when its caller asks (Ctrl-C in Python): the caller installs a
//! question for the duration of a call, and the engine's loops ask it between steps of work
//! on the calling thread, where a binding can look for signals.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// The least time between two questions: often enough that Ctrl-C feels immediate, seldom
/// enough that asking (a binding takes its interpreter's lock) costs nothing measurable.
pub const ASK_EVERY: Duration = Duration::from_millis(20);

struct Question {
    ask: Box<dyn FnMut() -> bool>,
    next: Instant,
    /// Once asked to stop, the call stays stopped: the answer is not asked again.
    stopped: bool,
}

thread_local! {
    static QUESTION: RefCell<Option<Question>> = const { RefCell::new(None) };
}

/// Runs `work` on this thread with `ask` as the question [`requested`] puts: first once
/// [`ASK_EVERY`] has passed (a short call is never asked), then at most once per
/// `ASK_EVERY`, never on other threads, and not again once it said stop. The question in
/// place before comes back afterwards, so calls may nest.
///
/// ```
/// use astw_core::interrupt::{asking, requested, ASK_EVERY};
/// let stopped = asking(|| true, || {
///     let at_once = requested();
///     std::thread::sleep(ASK_EVERY);
///     (at_once, requested())
/// });
/// assert_eq!(stopped, (false, true));
/// assert!(!requested());
/// ```
pub fn asking<R>(ask: impl FnMut() -> bool + 'static, work: impl FnOnce() -> R) -> R {
    asking_after(ASK_EVERY, ask, work)
}

/// [`asking`], first asked once `first` has passed.
fn asking_after<R>(first: Duration, ask: impl FnMut() -> bool + 'static, work: impl FnOnce() -> R) -> R {
    struct Restore(Option<Question>);
    impl Drop for Restore {
        fn drop(&mut self) {
            QUESTION.set(self.0.take());
        }
    }
    let question = Question { ask: Box::new(ask), next: Instant::now() + first, stopped: false };
    let _restore = Restore(QUESTION.replace(Some(question)));
    work()
}

/// Whether the caller asks this thread's work to stop (false where nobody asks).
pub fn requested() -> bool {
    let Some(mut question) = QUESTION.take() else { return false };
    let now = Instant::now();
    // Taken out while asked: the question may run code that calls into the engine again.
    if !question.stopped && now >= question.next {
        question.next = now + ASK_EVERY;
        question.stopped = (question.ask)();
    }
    let stopped = question.stopped;
    QUESTION.with_borrow_mut(|slot| {
        slot.get_or_insert(question);
    });
    stopped
}

/// Waits for `done`'s message (or for its sender to go), asking meanwhile; once asked to
/// stop, sets `stop` for the threads that read it and goes on waiting. Whether it was asked.
pub fn wait(done: &Receiver<()>, stop: &AtomicBool) -> bool {
    loop {
        if requested() {
            stop.store(true, Ordering::Relaxed);
        }
        if !matches!(done.recv_timeout(ASK_EVERY), Err(RecvTimeoutError::Timeout)) {
            return requested();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;
    use std::sync::Arc;

    /// [`asking`], asked at the first [`requested`]: what a test can count on.
    fn at_once<R>(ask: impl FnMut() -> bool + 'static, work: impl FnOnce() -> R) -> R {
        asking_after(Duration::ZERO, ask, work)
    }

    #[test]
    fn the_question_is_put_at_once_then_at_most_once_per_interval_and_only_on_its_thread() {
        let asked = Arc::new(AtomicUsize::new(0));
        let counter = Arc::clone(&asked);
        let answers = at_once(
            move || counter.fetch_add(1, Ordering::Relaxed) >= 1,
            || {
                let first = requested();
                let soon = (0..1000).any(|_| requested());
                std::thread::sleep(ASK_EVERY);
                let late = requested();
                std::thread::sleep(ASK_EVERY);
                let again = requested();
                let elsewhere = std::thread::scope(|scope| scope.spawn(requested).join().unwrap());
                [first, soon, late, again, elsewhere]
            },
        );
        assert_eq!(answers, [false, false, true, true, false]);
        assert_eq!(asked.load(Ordering::Relaxed), 2, "a call asked to stop stays stopped, unasked");
        assert!(!requested(), "the question ends with the call");
    }

    #[test]
    fn a_wait_asks_sets_the_stop_flag_and_still_waits_for_the_work() {
        let (done, finished) = std::sync::mpsc::channel();
        let stop = AtomicBool::new(false);
        let stopped = at_once(
            || true,
            || {
                std::thread::scope(|scope| {
                    scope.spawn(|| {
                        while !stop.load(Ordering::Relaxed) {
                            std::thread::yield_now();
                        }
                        done.send(()).unwrap();
                    });
                    wait(&finished, &stop)
                })
            },
        );
        assert!(stopped && stop.load(Ordering::Relaxed));
        let (done, finished) = std::sync::mpsc::channel::<()>();
        drop(done);
        assert!(!at_once(|| false, || wait(&finished, &AtomicBool::new(false))));
    }

    #[test]
    fn nested_calls_restore_the_outer_question() {
        let answer = at_once(
            || true,
            || {
                at_once(|| false, || assert!(!requested()));
                requested()
            },
        );
        assert!(answer);
    }

    /// Every call that may run long stops at once when asked, with nothing half-returned: a
    /// stopped stream refuses every later call (the windows the stopped call had completed
    /// are gone), and a stopped recording's frames or file read return nothing.
    #[test]
    fn every_long_call_stops_when_asked_and_a_stopped_stream_refuses_to_go_on() {
        use crate::io::{DecodeError, Reader, ReaderOptions};
        use crate::testing::{config, Scene};
        use crate::{frames, FramePlan, FrameStream, FramesError, InputError, Partitioner, Representation, Steps};
        let scene = Scene::new(600_000, true);
        let events = scene.view(0..scene.len());
        let stopped = |result: Result<(), InputError>| matches!(result, Err(InputError::Interrupted));
        let refused = |result: Result<(), InputError>| matches!(result, Err(InputError::WasInterrupted));

        let mut partitioner = Partitioner::new(config(), None).unwrap();
        assert!(stopped(at_once(|| true, || partitioner.push(&events).map(drop))));
        assert!(refused(partitioner.check(&scene.view(0..1))));
        assert!(refused(partitioner.push(&scene.view(0..1)).map(drop)));
        assert!(refused(partitioner.advance(1 << 40).map(drop)));
        assert!(refused(partitioner.flush().map(drop)));

        let mut partitioner = Partitioner::new(config(), None).unwrap();
        let mut steps = Steps::new(&partitioner, &events, 1_000).unwrap();
        assert!(stopped(at_once(|| true, || steps.step(&mut partitioner, &events, |_| ()).map(drop))));
        assert!(refused(steps.step(&mut partitioner, &events, |_| ()).map(drop)), "not a silent end");

        for threads in [1, 2] {
            let made = at_once(|| true, || frames(&config(), None, &events, Representation::Count, None, threads));
            assert!(matches!(made, Err(FramesError::Input(InputError::Interrupted))), "{threads} threads");
            let plan = FramePlan::new(
                &config(),
                None,
                &events,
                Representation::Count,
                crate::FrameDtype::Float32,
                None,
                threads,
            )
            .unwrap();
            let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
            let rendered = at_once(|| true, || plan.render_into_zeroed(&events, &mut out));
            assert!(matches!(rendered, Err(FramesError::Input(InputError::Interrupted))), "{threads} threads");
            assert!(plan.render_into_zeroed(&events, &mut out).is_ok());
        }

        let mut stream = FrameStream::new(config(), None, Representation::Count, None).unwrap();
        let pushed = at_once(|| true, || stream.push::<f32>(&events).map(drop));
        assert!(matches!(pushed, Err(FramesError::Input(InputError::Interrupted))));
        assert!(matches!(stream.push::<f32>(&scene.view(0..1)), Err(FramesError::Input(InputError::WasInterrupted))));

        let path = std::env::temp_dir().join(format!("astw-interrupt-{}.dat", std::process::id()));
        let mut file = b"% Data file containing Event2D events.\n% Height 48\n% Width 64\n\x00\x08".to_vec();
        for i in 0..scene.len() {
            let data = u32::from(scene.x[i]) | u32::from(scene.y[i]) << 14 | u32::from(scene.p[i]) << 28;
            file.extend((scene.t[i] as u32).to_le_bytes().into_iter().chain(data.to_le_bytes()));
        }
        std::fs::write(&path, file).unwrap();
        let open = || Reader::open(path.to_str().unwrap(), ReaderOptions::default()).unwrap();
        let read = at_once(|| true, || open().read_to_end());
        assert!(matches!(read, Err(DecodeError::Interrupted { .. })));
        let mut out = vec![0u8; scene.len() * crate::EVENT_RECORD_SIZE];
        assert!(matches!(at_once(|| true, || open().read_into(&mut out)), Err(DecodeError::Interrupted { .. })));
        assert_eq!(open().read_to_end().unwrap().len(), out.len(), "read whole when nobody asks");
        std::fs::remove_file(path).unwrap();
    }
}
