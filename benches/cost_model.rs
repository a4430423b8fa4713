//! `cargo bench --bench cost_model`: fits time = a x events + b x (ticks x patches) +
//! c x selected events over runs that vary each term (patch size, rate, sensor size, fixed
//! windows), and prints one markdown table of the runs and the fitted a, b, c in ns.
//!
//! a and b come from ticks-only runs (ingest, counts, clock and the per-tick grid work); c
//! from the extra time of materializing every window's ascending indices over the same run.
//! Each time is the best of five.

#[path = "common/mod.rs"]
mod common;

use std::time::Instant;

use astw_core::Config;
use common::{run, sparklers, uniform, Stream};

struct Sample {
    label: String,
    events: f64,
    patch_ticks: f64,
    selected: f64,
    ticks_only: f64,
    with_indices: f64,
}

fn best_of(runs: usize, mut job: impl FnMut()) -> f64 {
    (0..runs)
        .map(|_| {
            let start = Instant::now();
            job();
            start.elapsed().as_secs_f64() * 1e9
        })
        .fold(f64::INFINITY, f64::min)
}

fn measure(label: String, stream: &Stream, config: &Config) -> Sample {
    let (mut ticks, mut selected) = (0u64, 0u64);
    run(config, stream, |tick| {
        ticks += 1;
        selected += tick.selection.count() as u64;
    });
    let patches = config.grid_shape().0 * config.grid_shape().1;
    let ticks_only = best_of(5, || run(config, stream, |_| {}));
    let with_indices = best_of(5, || {
        run(config, stream, |tick| {
            std::hint::black_box(tick.selection.indices());
        })
    });
    Sample {
        label,
        events: stream.len() as f64,
        patch_ticks: (ticks * patches as u64) as f64,
        selected: selected as f64,
        ticks_only,
        with_indices,
    }
}

/// Least squares for time = a x events + b x patch_ticks (normal equations, 2 x 2).
fn fit_ab(samples: &[Sample]) -> (f64, f64) {
    let (mut ee, mut ep, mut pp, mut et, mut pt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for s in samples {
        // Relative weighting: every run counts alike, whatever its length.
        let w = 1.0 / (s.ticks_only * s.ticks_only);
        ee += w * s.events * s.events;
        ep += w * s.events * s.patch_ticks;
        pp += w * s.patch_ticks * s.patch_ticks;
        et += w * s.events * s.ticks_only;
        pt += w * s.patch_ticks * s.ticks_only;
    }
    let det = ee * pp - ep * ep;
    ((et * pp - pt * ep) / det, (ee * pt - ep * et) / det)
}

fn main() {
    let mut samples = Vec::new();
    if let Some(stream) = sparklers(3) {
        for patch_size in [2, 4, 8, 16] {
            let config = Config { patch_size, ..Config::new(640, 480).unwrap() };
            samples.push(measure(format!("{} s={patch_size}", stream.name), &stream, &config));
        }
        // The same events and patches at 20x as many ticks: what separates b from a.
        for window in [1_000, 5_000, 20_000] {
            let fixed = Config { dt_min: window, dt_max: window, ..Config::new(640, 480).unwrap() };
            samples.push(measure(format!("{} fixed {} ms", stream.name, window / 1_000), &stream, &fixed));
        }
    }
    for (width, height) in [(640, 480), (1280, 720)] {
        for rate in [1e6, 10e6, 50e6] {
            let stream = uniform(width, height, rate, 1_000_000);
            let config = Config::new(width, height).unwrap();
            samples.push(measure(format!("{} {width}x{height}", stream.name), &stream, &config));
        }
        let stream = uniform(width, height, 10e6, 1_000_000);
        for window in [100, 1_000] {
            let fixed = Config { dt_min: window, dt_max: window, ..Config::new(width, height).unwrap() };
            let label = format!("{} {width}x{height} fixed {window} us", stream.name);
            samples.push(measure(label, &stream, &fixed));
        }
    }
    let (a, b) = fit_ab(&samples);
    let extra: Vec<(f64, f64)> = samples.iter().map(|s| (s.selected, s.with_indices - s.ticks_only)).collect();
    let c = extra.iter().map(|(s, t)| s * t).sum::<f64>() / extra.iter().map(|(s, _)| s * s).sum::<f64>();
    println!("| run | events | ticks x patches | selected | ticks only ns/ev | with indices ns/ev | model ns/ev |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for s in &samples {
        let model = a * s.events + b * s.patch_ticks + c * s.selected;
        println!(
            "| {} | {:.0} | {:.0} | {:.0} | {:.1} | {:.1} | {:.1} |",
            s.label,
            s.events,
            s.patch_ticks,
            s.selected,
            s.ticks_only / s.events,
            s.with_indices / s.events,
            model / s.events
        );
    }
    println!();
    println!("cost model: a = {a:.2} ns per event, b = {b:.2} ns per patch-tick, c = {c:.2} ns per selected event");
}
