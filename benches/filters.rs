//! The event filters per event (criterion): refractory periods, background activity and hot
//! pixels on the looped sparklers recording (or a uniform stream without shared/data).
//!
//!     cargo bench -p astw-core --bench filters

mod common;

use astw_core::{BackgroundActivity, Filter, HotPixels, Refractory};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};

fn filters(c: &mut Criterion) {
    let stream = common::sparklers(3).unwrap_or_else(|| common::uniform(640, 480, 10.0, 1_000_000));
    let events = stream.view(0..stream.len());
    let (width, height) = (stream.width, stream.height);
    let mut group = c.benchmark_group("filters");
    group.throughput(Throughput::Elements(stream.len() as u64));
    group.sample_size(20);
    // The filters' state (a timestamp or a count per pixel) is made outside the timing, as a
    // stream makes it once, and copied warm: a new filter's zeroed pages are the kernel's, paid
    // for as events first touch them, which a stream does once.
    let large = BatchSize::LargeInput;
    let refractory = Refractory::new(width, height, 1_000).unwrap();
    group.bench_function("refractory_1ms", |b| {
        b.iter_batched(|| refractory.clone(), |mut f| f.kept(&events).len(), large)
    });
    let background = BackgroundActivity::new(width, height, 10_000).unwrap();
    group.bench_function("background_activity_10ms", |b| {
        b.iter_batched(|| background.clone(), |mut f| f.kept(&events).len(), large)
    });
    let hot = HotPixels::new(width, height, 20_000, 10.0, 20).unwrap();
    group.bench_function("hot_pixels_20ms", |b| b.iter_batched(|| hot.clone(), |mut f| f.kept(&events).len(), large));
    group.finish();
}

criterion_group!(benches, filters);
criterion_main!(benches);
