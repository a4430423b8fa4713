//! The window controllers per event (criterion), on the looped sparklers recording (or a
//! uniform stream without shared/data): the clock alone with the paper's rule and with the
//! occupancy controller, and both with every window's indices. The controller's own cost is
//! the difference of each pair.
//!
//!     cargo bench -p astw-core --bench controller

mod common;

use std::time::Duration;

use astw_core::{ticks, Config, Controller};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn controllers(c: &mut Criterion) {
    let stream = common::sparklers(3).unwrap_or_else(|| common::uniform(640, 480, 5e6, 1_500_000));
    let events = stream.view(0..stream.len());
    let paper = Config::new(stream.width, stream.height).unwrap();
    let occupancy = Config { controller: Controller::Occupancy, ..paper.clone() };
    let mut group = c.benchmark_group("controller");
    group.throughput(Throughput::Elements(stream.len() as u64));
    group.sample_size(20).measurement_time(Duration::from_secs(5));
    for (name, config) in [("paper", &paper), ("occupancy", &occupancy)] {
        group.bench_function(format!("{name}/clock_only"), |b| b.iter(|| ticks(config, None, &events).unwrap().len()));
        group.bench_function(format!("{name}/with_indices"), |b| {
            b.iter(|| {
                let mut selected = 0;
                common::run(config, &stream, |tick| selected += tick.selection.indices().len());
                selected
            })
        });
    }
    group.finish();
}

criterion_group!(benches, controllers);
criterion_main!(benches);
