//! Any bytes, as a DAT, EVT 2.0 or EVT 3.0 file (the first byte picks the format): decoding
//! returns events or an error, never a panic, a hang or an unbounded allocation.
#![no_main]

use astw_core::io::{Format, Monotonic, Reader, ReaderOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&selector, body)) = data.split_first() else { return };
    let format = [Format::Dat, Format::Evt2, Format::Evt3][usize::from(selector % 3)];
    let monotonic = if selector & 4 == 0 { Monotonic::Error } else { Monotonic::Clamp };
    let path = std::env::temp_dir().join(format!("astw-fuzz-{}.bin", std::process::id()));
    std::fs::write(&path, body).expect("temp file");
    let options = ReaderOptions { format: Some(format), width: Some(1280), height: Some(720), monotonic, ..Default::default() };
    if let Ok(mut reader) = Reader::open(path.to_str().expect("utf-8 temp path"), options) {
        while let Ok(records) = reader.next_chunk(4096) {
            if records.is_empty() {
                break;
            }
        }
    }
});
