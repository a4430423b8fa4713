//! The inputs the decoders' fuzzing kept (`fuzz/seeds/decode`), decoded as the fuzz target
//! decodes them: each must give events or an error, never a panic.

use std::path::Path;

use astw_core::io::{Format, Monotonic, Reader, ReaderOptions};

#[test]
fn fuzz_seeds_decode_or_fail_cleanly() {
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/decode");
    let mut tried = 0;
    for entry in std::fs::read_dir(&seeds).expect("the seeds folder") {
        let data = std::fs::read(entry.expect("a seed").path()).expect("a readable seed");
        let Some((&selector, body)) = data.split_first() else { continue };
        let format = [Format::Dat, Format::Evt2, Format::Evt3][usize::from(selector % 3)];
        let monotonic = if selector & 4 == 0 { Monotonic::Error } else { Monotonic::Clamp };
        let path = std::env::temp_dir().join(format!("astw-seed-{}-{tried}.bin", std::process::id()));
        std::fs::write(&path, body).expect("temp file");
        let options = ReaderOptions {
            format: Some(format),
            width: Some(1280),
            height: Some(720),
            monotonic,
            ..Default::default()
        };
        if let Ok(mut reader) = Reader::open(path.to_str().expect("utf-8 temp path"), options) {
            while let Ok(records) = reader.next_chunk(4096) {
                if records.is_empty() {
                    break;
                }
            }
        }
        std::fs::remove_file(&path).ok();
        tried += 1;
    }
    assert!(tried >= 10, "only {tried} seeds");
}

/// The file policy keeps `t_start <= t < t_end` even at the ends of the i64 range: an end of
/// `i64::MAX` once read as "no end" and kept events at `i64::MAX` (found by `cargo fuzz run
/// policy`; its input is `fuzz/seeds/policy/end-at-i64-max`).
#[test]
fn the_policy_keeps_the_range_at_the_ends_of_i64() {
    use astw_core::io::ColumnPolicy;
    use astw_core::{EventSource, RecordsView};

    let t = [i64::MIN, 5, i64::MAX - 1, i64::MAX];
    let (x, y, p) = ([1, 2, 3, 4], [0, 0, 0, 0], [1, 0, 1, 0]);
    let options = ReaderOptions {
        width: Some(8),
        height: Some(8),
        t_start: Some(i64::MIN),
        t_end: Some(i64::MAX),
        ..Default::default()
    };
    let mut policy = ColumnPolicy::new("seed.h5", &options, None).expect("valid options");
    let records = policy.apply(&x, &y, &t, &p).expect("in order and inside the sensor");
    let view = RecordsView::new(&records).expect("whole records");
    assert_eq!((0..view.len()).map(|i| view.t(i)).collect::<Vec<_>>(), vec![i64::MIN, 5, i64::MAX - 1]);
    assert!(policy.past_end());
    let seed = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/policy/end-at-i64-max");
    assert!(seed.is_file(), "the fuzzer's input is kept");
}
