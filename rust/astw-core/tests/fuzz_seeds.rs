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
        let options =
            ReaderOptions { format: Some(format), width: Some(1280), height: Some(720), monotonic, ..Default::default() };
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
