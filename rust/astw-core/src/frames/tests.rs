use super::*;
use crate::{narrow_i16, narrow_u8, EventsView};

/// A bursty pseudo-random stream: dense clusters and quiet stretches, so windows vary.
fn stream(n: usize) -> (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>) {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        state >> 33
    };
    let (mut x, mut y, mut t, mut p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut now = 0i64;
    for i in 0..n {
        now += if (i / 500) % 3 == 0 { (next() % 5) as i64 } else { (next() % 400) as i64 };
        let cluster = (i / 500) % 4;
        x.push((cluster * 12 + (next() % 10) as usize) as u16);
        y.push((next() % 32) as u16);
        t.push(now);
        p.push((next() % 2) as u8);
    }
    (x, y, t, p)
}

#[test]
fn every_rendering_path_gives_the_same_frames() {
    let (x, y, t, p) = stream(20_000);
    let events = EventsView::from_slices(&x, &y, &t, &p);
    let at: Vec<i64> = (0..40).map(|i| 3_000 + (i * 7_919) % 900_000).collect();
    let adaptive =
        |patch_size| Config { patch_size, dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
    let fixed = Config { dt_min: 2_000, dt_max: 2_000, ..adaptive(4) };
    let global = Config { patch_size: 48, ..adaptive(4) };
    // Patches of 4 keep run-length lookbacks far below the frames' size (windows planned
    // by the counting pass, rendered from the index); single-pixel patches with varied
    // lookbacks do not (the clock runs again while workers render). Fixed windows and a
    // single patch need no index: each window's range of the stream, rendered in stream
    // order (the voxel grid's grouped by patch on the spot).
    let stack = Representation::StackedHistogram { bins: 3, cutoff: 2 };
    for (config, representation, path) in [
        (adaptive(4), Representation::Count, ["one thread", "index"]),
        (adaptive(1), Representation::Binary, ["one thread", "clock again"]),
        (adaptive(2), Representation::Voxel { bins: 3 }, ["one thread", "index"]),
        (fixed.clone(), Representation::TimeSurface, ["ranges"; 2]),
        (fixed.clone(), Representation::ExpTimeSurface { tau: 700 }, ["ranges"; 2]),
        (fixed.clone(), Representation::Count, ["ranges"; 2]),
        (fixed.clone(), Representation::Binary, ["ranges"; 2]),
        (fixed.clone(), stack, ["ranges"; 2]),
        (fixed, Representation::Voxel { bins: 4 }, ["ranges"; 2]),
        (global.clone(), stack, ["ranges"; 2]),
        (global, Representation::Count, ["ranges"; 2]),
    ] {
        // The reference: every window rendered at its tick from the streaming buckets.
        let mut stream = FrameStream::new(config.clone(), None, representation, None).unwrap();
        let (mut all, rest) = (stream.push::<f32>(&events).unwrap(), stream.flush::<f32>().unwrap());
        all.t_end.extend(rest.t_end);
        all.data.extend(rest.data);
        assert!(all.data.iter().any(|&value| value != 0.0));
        for times in [None, Some(&at[..])] {
            // With `at`, each time takes the latest window ending at or before it.
            let taken: Vec<usize> = match times {
                None => (0..all.t_end.len()).collect(),
                Some(times) => times.iter().map(|&time| all.t_end.partition_point(|&end| end <= time) - 1).collect(),
            };
            let expected_t_end: Vec<i64> = taken.iter().map(|&k| all.t_end[k]).collect();
            let expected: Vec<f32> =
                taken.iter().flat_map(|&k| all.data[k * all.frame_len..][..all.frame_len].to_vec()).collect();
            for threads in [1, 2, 3] {
                let plan = FramePlan::new(&config, None, &events, representation, FrameDtype::Float32, times, threads)
                    .unwrap();
                let taken = match (&plan.grouping, plan.windows.is_some()) {
                    (Some(Grouping::Index(_)), true) => "index",
                    (Some(Grouping::Index(_)), false) => "clock again",
                    (Some(Grouping::Ranges(_)), _) => "ranges",
                    (None, _) => "one thread",
                };
                let case = format!("{representation:?}, patch size {}, {threads} threads", config.patch_size);
                assert_eq!(taken, path[usize::from(threads > 1)], "{case}");
                let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
                assert_eq!(plan.render_into_zeroed(&events, &mut out).unwrap(), expected_t_end, "{case}");
                assert!(out == expected, "{case}, at: {}", times.is_some());
            }
        }
    }
}

#[test]
fn fixed_windows_in_closed_form_equal_the_clocks() {
    let (x, y, mut t, p) = stream(6_000);
    // The last event exactly on a tick of the 1 ms windows (which start at the first event).
    t[5_999] = t[0] + 1_000 * ((t[5_998] - t[0]) / 1_000 + 1);
    for (dt, t0, events) in
        [(1_000, None, 6_000), (2_000, Some(-7), 6_000), (777, None, 1), (50_000, Some(0), 3_000), (3, None, 40)]
    {
        let view = EventsView::from_slices(&x[..events], &y[..events], &t[..events], &p[..events]);
        let config = Config { dt_min: dt, dt_max: dt, t_ref: 20_000, ..Config::new(48, 32).unwrap() };
        let (first, last) = (t0.unwrap_or(t[0]) + dt, t[events - 1]);
        // Unsorted, repeated, on and between ticks, and past the end (none before the first
        // tick, which the requests' check refuses).
        let at = [last.max(first), first, first + 3 * dt, first + dt - 1, last + 5 * dt, first];
        for times in [None, Some(&at[..])] {
            let clock = Partitioner::clock_only(config.clone(), t0).unwrap();
            let expected = planned_windows(clock, &view, times, 1 << 30).unwrap();
            assert!(expected.2.as_ref().is_some_and(|windows| !windows.is_empty()));
            assert_eq!(fixed_windows(&config, t0, &view, times), Some(expected), "dt {dt}, {events} events");
        }
    }
    let adaptive = Config { dt_min: 200, dt_max: 2_000, ..Config::new(48, 32).unwrap() };
    let view = EventsView::from_slices(&x, &y, &t, &p);
    assert_eq!(fixed_windows(&adaptive, None, &view, None), None, "not fixed: the clock decides");
    let late = [1i64 << 62];
    let near_the_end = EventsView::from_slices(&x[..1], &y[..1], &late, &p[..1]);
    let long = Config { dt_min: i64::MAX / 2, dt_max: i64::MAX / 2, ..adaptive };
    assert_eq!(fixed_windows(&long, None, &near_the_end, None), None, "a tick past i64");
}

#[test]
fn frames_too_large_to_allocate_are_refused_before_the_clock_runs() {
    let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 1 << 50], [1u8, 0]);
    let events = EventsView::from_slices(&x, &y, &t, &p);
    let frame_bytes = 2 * 640 * 480 * 4;
    for config in
        [Config { dt_min: 1_000, dt_max: 1_000, ..Config::new(640, 480).unwrap() }, Config::new(640, 480).unwrap()]
    {
        let frames_at_least = (1usize << 50) / config.dt_max as usize + 1;
        for threads in [1, 2] {
            let refused = frames(&config, None, &events, Representation::Count, None, threads);
            assert_eq!(
                refused,
                Err(FramesError::Representation(RepresentationError::TooLarge {
                    frames: frames_at_least,
                    frame_bytes
                }))
            );
        }
    }
    // A stream refuses, unchanged, a push or a watermark past a pause whose frames would
    // not fit, and goes on from where it was.
    let config = Config::new(640, 480).unwrap();
    let mut stream = FrameStream::new(config.clone(), None, Representation::Count, None).unwrap();
    let one = |i: usize| EventsView::from_slices(&x[i..i + 1], &y[i..i + 1], &t[i..i + 1], &p[i..i + 1]);
    assert!(stream.push::<f32>(&one(0)).unwrap().t_end.is_empty());
    let frames_at_least = ((1usize << 50) - config.dt_min as usize) / config.dt_max as usize + 1;
    assert_eq!(
        stream.push::<f32>(&one(1)),
        Err(FramesError::Representation(RepresentationError::TooLarge { frames: frames_at_least, frame_bytes }))
    );
    assert!(matches!(
        stream.advance::<f32>(1 << 50),
        Err(FramesError::Representation(RepresentationError::TooLarge { .. }))
    ));
    assert_eq!(stream.partitioner().pushed(), 1);
    let later = stream.push::<f32>(&EventsView::from_slices(&[3], &[4], &[3 * config.dt_min], &[1])).unwrap();
    assert_eq!(later.t_end, vec![config.dt_min], "the first window, T_0 = t_start + dt_min");
    assert!(check_room(usize::MAX / 2, 3).is_err(), "the product overflows");
    assert!(check_room(1 << 18, 4096).is_ok(), "1 GiB of address space");
}

/// A frame (or a voxel scratch) too large for memory is refused where it would be made:
/// a stream at construction, a window's `to_frame`, and a stream with `at` before a call
/// answering more requested times than their frames could take.
#[test]
fn one_frame_too_large_to_allocate_is_refused() {
    let huge = Config { width: 65_535, height: 65_535, patch_size: 256, ..Config::new(64, 48).unwrap() };
    let stacked = Representation::StackedHistogram { bins: 10, cutoff: 10 };
    let frame_bytes = 20 * 65_535 * 65_535 * 4;
    let refused = FrameStream::new(huge.clone(), None, stacked, None).map(|_| ());
    assert_eq!(refused, Err(FramesError::Representation(RepresentationError::FrameTooLarge { frame_bytes })));
    // One patch over the whole sensor: the voxel scratch is a frame of float64 per bin.
    let global = Config { patch_size: 65_535, kernel: 1, ..huge.clone() };
    let scratch = 1024 * 65_535 * 65_535 * 8;
    let refused = FrameStream::new(global, None, Representation::Voxel { bins: 1024 }, None).map(|_| ());
    assert_eq!(refused, Err(FramesError::Representation(RepresentationError::FrameTooLarge { frame_bytes: scratch })));
    let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 5_000], [1u8, 0]);
    let mut partitioner = Partitioner::new(huge, None).unwrap();
    let windows = partitioner.push(&EventsView::from_slices(&x, &y, &t, &p)).unwrap();
    assert_eq!(windows[0].to_frame::<f32>(stacked), Err(RepresentationError::FrameTooLarge { frame_bytes }));
    // 2^24 requested times, one per ms: 400 GB of frames, all below the second event.
    let config = Config::new(64, 48).unwrap();
    let at: Vec<i64> = (0..1 << 24).map(|i| 1_000 + 1_000 * i).collect();
    let mut stream = FrameStream::new(config.clone(), None, Representation::Count, Some(at)).unwrap();
    let (x, y, t, p) = ([1u16, 2], [1u16, 3], [0i64, 1 << 35], [1u8, 0]);
    assert!(stream.push::<f32>(&EventsView::from_slices(&x[..1], &y[..1], &t[..1], &p[..1])).unwrap().t_end.is_empty());
    let frame_bytes = 2 * 64 * 48 * 4;
    let refused = stream.push::<f32>(&EventsView::from_slices(&x[1..], &y[1..], &t[1..], &p[1..]));
    assert_eq!(
        refused,
        Err(FramesError::Representation(RepresentationError::TooLarge { frames: 1 << 24, frame_bytes }))
    );
    assert_eq!(
        stream.flush::<f32>(),
        Err(FramesError::Representation(RepresentationError::TooLarge { frames: 1 << 24, frame_bytes }))
    );
    assert_eq!(stream.partitioner().pushed(), 1, "refused unchanged");
    // Through the pause in steps: each answers the times its ticks reach, a few at a time.
    let few = stream.advance::<f32>(101_000).unwrap();
    let most = (101_000 + config.dt_max - 1_000) as usize / 1_000;
    assert!((100..=most).contains(&few.t_end.len()), "{} frames", few.t_end.len());
    assert_eq!(few.data.len(), few.t_end.len() * 2 * 64 * 48);
}

#[test]
fn the_grouping_is_held_only_when_small_beside_the_frames() {
    let (x, y, t, p) = stream(20_000);
    let events = EventsView::from_slices(&x, &y, &t, &p);
    let config = Config { dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
    let span_windows = (t[t.len() - 1] - t[0]) as usize / 20_000 + 1;
    let grouped = 20_000 * std::mem::size_of::<Event>();
    assert!(grouping_fits(&config, None, &events, None, (1, 2), grouped));
    assert!(!grouping_fits(&config, None, &events, None, (grouped / span_windows - 1, 2), 0));
    assert!(grouping_fits(&config, None, &events, None, (grouped / span_windows + 1, 2), 0));
    assert!(!grouping_fits(&config, None, &events, Some(&[5_000; 3]), (grouped / 3 - 1, 2), 0));
    assert!(grouping_fits(&config, None, &events, Some(&[5_000; 3]), (grouped / 3, 2), 0));
    // On the finest grid (2^24 patches) the cursors of 256 rendering threads, 200 GB, do not
    // fit beside a short recording, where one thread's do.
    let fine = Config { width: 65_535, height: 65_535, patch_size: 16, ..config };
    assert!(grouping_fits(&fine, None, &events, None, (1, 1), grouped));
    assert!(!grouping_fits(&fine, None, &events, None, (1, 256), grouped));
}

#[test]
fn clock_only_ticks_equal_the_full_partitioners() {
    let (x, y, t, p) = stream(20_000);
    let events = EventsView::from_slices(&x, &y, &t, &p);
    let config = Config { dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
    let mut full = Partitioner::new(config.clone(), None).unwrap();
    let mut expected = Vec::new();
    feed(&mut full, &events, |tick| expected.push(tick.t_end)).unwrap();
    assert!(expected.len() > 50);
    assert_eq!(ticks(&config, None, &events).unwrap(), expected);
}

/// Every representation rendered straight into int16 and uint8 (counts past both ranges,
/// clipped counts with a cutoff past uint8's, sparse and dense voxel patches) equals the
/// float32 frames narrowed, bit for bit, on one thread and on two.
#[test]
fn frames_in_integers_equal_float32_narrowed() {
    let (x, y, t, p) = stream(30_000);
    let events = EventsView::from_slices(&x, &y, &t, &p);
    let config = Config { patch_size: 4, dt_min: 200, t_ref: 20_000, dt_max: 400_000, ..Config::new(48, 32).unwrap() };
    for representation in [
        Representation::Count,
        Representation::Binary,
        Representation::TimeSurface,
        Representation::ExpTimeSurface { tau: 300 },
        Representation::Voxel { bins: 4 },
        Representation::StackedHistogram { bins: 2, cutoff: 300 },
        Representation::StackedHistogram { bins: 3, cutoff: 2 },
    ] {
        for threads in [1, 2] {
            let plan =
                FramePlan::new(&config, None, &events, representation, FrameDtype::Float32, None, threads).unwrap();
            let mut floats = vec![0.0f32; plan.len() * plan.frame_len()];
            plan.render_into_zeroed(&events, &mut floats).unwrap();
            let (mut wide, mut narrow) = (vec![0i16; floats.len()], vec![0u8; floats.len()]);
            plan.render_into_zeroed(&events, &mut wide).unwrap();
            plan.render_into_zeroed(&events, &mut narrow).unwrap();
            let (mut want_wide, mut want_narrow) = (vec![0i16; floats.len()], vec![0u8; floats.len()]);
            narrow_i16(&floats, &mut want_wide);
            narrow_u8(&floats, &mut want_narrow);
            assert_eq!(wide, want_wide, "{representation:?} int16, {threads} threads");
            // Into memory holding anything: each frame cleared before it is rendered.
            let mut reused = vec![99i16; floats.len()];
            plan.render_into(&events, &mut reused).unwrap();
            assert_eq!(reused, want_wide, "{representation:?} int16 into reused memory");
            assert_eq!(narrow, want_narrow, "{representation:?} uint8, {threads} threads");
        }
    }
    // A hot pixel in one long window: counts past both integer ranges saturate alike.
    let hot: Vec<u16> = x.iter().enumerate().map(|(i, &x)| if i % 4 == 0 { x } else { 5 }).collect();
    let (hot_y, ones) = (vec![5u16; hot.len()], vec![1u8; hot.len()]);
    let (mut long_x, mut long_y, mut long_t, mut long_p) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for copy in 0..2 {
        long_x.extend(&hot);
        long_y.extend(&hot_y);
        long_t.extend(t.iter().map(|&time| time + copy * (t[t.len() - 1] + 1)));
        long_p.extend(&ones);
    }
    let hot = EventsView::from_slices(&long_x, &long_y, &long_t, &long_p);
    let long = Config { dt_min: 1 << 40, dt_max: 1 << 40, t_ref: 1 << 40, ..config };
    let plan = FramePlan::new(&long, None, &hot, Representation::Count, FrameDtype::Float32, None, 1).unwrap();
    let mut floats = vec![0.0f32; plan.len() * plan.frame_len()];
    plan.render_into_zeroed(&hot, &mut floats).unwrap();
    let mut wide = vec![0i16; floats.len()];
    plan.render_into_zeroed(&hot, &mut wide).unwrap();
    let mut want = vec![0i16; floats.len()];
    narrow_i16(&floats, &mut want);
    assert!(floats.iter().any(|&count| count > 32_767.0), "a count saturates int16");
    assert_eq!(wide, want);
}

/// A stream's frames rendered into slots the caller owns (garbage in them), and into a ring
/// of reused buffers cleared patch by patch, equal the frames it returns; a call with too
/// little room is refused and changes nothing.
#[test]
fn frames_into_caller_slots_and_a_reused_ring_equal_returned_frames() {
    let (x, y, t, p) = stream(30_000);
    let config = Config { patch_size: 4, dt_min: 200, t_ref: 20_000, dt_max: 20_000, ..Config::new(48, 32).unwrap() };
    for (representation, at) in [
        (Representation::Count, None),
        (Representation::Voxel { bins: 3 }, None),
        (Representation::StackedHistogram { bins: 2, cutoff: 3 }, Some((0..60).map(|i| 2_000 + i * 9_000).collect())),
    ] {
        let mut reference = FrameStream::new(config.clone(), None, representation, at.clone()).unwrap();
        let mut into = FrameStream::new(config.clone(), None, representation, at.clone()).unwrap();
        let len = reference.frame_len();
        let (mut ring, mut wrote) = (vec![vec![0i16; 64 * len]; 3], vec![Vec::new(); 3]);
        let (mut calls, mut cleared_less, mut below_bound) = (0, false, 0);
        let compare = |expected: Frames<i16>, slots_data: &[i16], filled: usize, t_end: &[i64]| {
            assert_eq!(t_end, &expected.t_end[..]);
            assert_eq!(&slots_data[..filled * len], &expected.data[..]);
        };
        for start in (0..x.len()).step_by(997) {
            let end = (start + 997).min(x.len());
            let chunk = EventsView::from_slices(&x[start..end], &y[start..end], &t[start..end], &p[start..end]);
            let expected = reference.push::<i16>(&chunk).unwrap();
            // A slot buffer too small for what the chunk completes is refused, unchanged; one
            // with room for just those, below the bound, is taken (they are counted).
            let most = into.most_frames_until(t[end - 1], (start == 0).then_some(t[0]), end - start);
            let needed = expected.t_end.len();
            assert!(needed <= most);
            if needed > 0 {
                let mut small = vec![0i16; (needed - 1) * len];
                let mut slots = FrameSlots::new(&mut small, len, None);
                assert!(matches!(into.push_into(&chunk, &mut slots), Err(FramesError::OutTooSmall { .. })));
                assert_eq!(into.partitioner().pushed(), start as u64);
            }
            if calls % 2 == 1 && needed < most {
                let mut exact = vec![0i16; needed * len];
                let mut slots = FrameSlots::new(&mut exact, len, None);
                into.push_into(&chunk, &mut slots).unwrap();
                let (filled, t_end) = (slots.filled(), slots.t_end.clone());
                compare(expected, &exact, filled, &t_end);
                (calls, below_bound) = (calls + 1, below_bound + 1);
                continue;
            }
            let slot = calls % 3;
            if ring[slot].len() < most * len {
                // Grown as the binding grows a ring buffer: new zeroed memory, nothing written.
                (ring[slot], wrote[slot]) = (vec![0; most * len], Vec::new());
            }
            let mut slots = FrameSlots::new(&mut ring[slot], len, Some(&mut wrote[slot]));
            into.push_into(&chunk, &mut slots).unwrap();
            let (filled, t_end) = (slots.filled(), slots.t_end.clone());
            cleared_less |= wrote[slot].iter().take(filled).any(|patches| !patches.is_empty() && patches.len() < 48);
            compare(expected, &ring[slot], filled, &t_end);
            calls += 1;
        }
        let expected = reference.flush::<i16>().unwrap();
        let mut garbage = vec![i16::MAX; 64 * len];
        let mut slots = FrameSlots::new(&mut garbage, len, None);
        into.flush_into(&mut slots).unwrap();
        let (filled, t_end) = (slots.filled(), slots.t_end.clone());
        compare(expected, &garbage, filled, &t_end);
        assert!(calls > 20 && cleared_less, "{calls} calls; a slot was cleared patch by patch: {cleared_less}");
        assert!(below_bound > 0, "{below_bound} pushes into room below the bound");
    }
}

/// With `at`, the clock stops past the latest requested time: an event 2^40 µs later (a
/// corrupt timestamp; 4.4 million windows of 250 ms) changes no frame, on any path, and a
/// stream's clock stays by the requested times rather than ticking up to it.
#[test]
fn no_tick_past_the_latest_requested_time_is_run() {
    let (mut x, mut y, mut t, mut p) = stream(5_000);
    let config = Config { dt_min: 200, t_ref: 20_000, ..Config::new(48, 32).unwrap() };
    let at = [40_000i64, 90_000, 150_000];
    let clean = EventsView::from_slices(&x, &y, &t, &p);
    let expected = frames_of(&config, &clean, &at);
    x.push(1);
    y.push(1);
    t.push(1 << 40);
    p.push(1);
    let far = EventsView::from_slices(&x, &y, &t, &p);
    assert_eq!(frames_of(&config, &far, &at), expected);
    let mut stream = FrameStream::new(config.clone(), None, Representation::Count, Some(at.to_vec())).unwrap();
    let (pushed, flushed) = (stream.push::<f32>(&far).unwrap(), stream.flush::<f32>().unwrap());
    assert_eq!([pushed.t_end, flushed.t_end].concat(), expected.0);
    assert_eq!(stream.partitioner().pushed(), far.len() as u64);
    assert!(stream.partitioner().next_tick().is_some_and(|next| next <= at[2] + config.dt_max));
}

/// `t_end` and frames of `events` at `at`, by the plan on 1 and 2 threads (which must agree).
fn frames_of(config: &Config, events: &impl EventSource, at: &[i64]) -> (Vec<i64>, Vec<f32>) {
    let [one, two] = [1, 2].map(|threads| {
        let plan = FramePlan::new(config, None, events, Representation::Count, FrameDtype::Float32, Some(at), threads);
        let plan = plan.unwrap();
        let mut out = vec![0.0f32; plan.len() * plan.frame_len()];
        (plan.render_into_zeroed(events, &mut out).unwrap(), out)
    });
    assert_eq!(one, two);
    one
}
