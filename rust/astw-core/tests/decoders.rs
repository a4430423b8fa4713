//! Each decoder equals the decoded references of shared/data/real exactly, whole and chunked.

use std::path::{Path, PathBuf};

use astw_core::io::{Monotonic, Reader, ReaderOptions};

fn real(name: &str) -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(name);
    path.is_file().then_some(path)
}

/// The packed records of a reference `.npy` (v1 header, then 13-byte records).
fn reference(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[10 + header..].to_vec()
}

fn decode(path: &Path, chunk: usize, options: ReaderOptions) -> Vec<u8> {
    let mut reader = Reader::open(path.to_str().unwrap(), options).unwrap();
    let mut all = Vec::new();
    loop {
        let records = reader.next_chunk(chunk).unwrap();
        if records.is_empty() {
            return all;
        }
        assert!(records.len() / 13 <= chunk + 11);
        all.extend(records);
    }
}

#[test]
fn decoders_match_references() {
    for (raw, npy, width) in [
        ("sparklers_evt2.raw", "sparklers_evt2.npy", 640),
        ("driving_evt3.raw", "driving_evt3.npy", 1280),
        ("ncars_sample.dat", "ncars_sample.npy", 120),
    ] {
        let (Some(raw), Some(npy)) = (real(raw), real(npy)) else {
            eprintln!("shared/data/real is absent: skipped");
            return;
        };
        let options = ReaderOptions { width: Some(120), height: Some(100), ..Default::default() };
        let expected = reference(&npy);
        for chunk in [1 << 20, 4096, 777] {
            let got = decode(&raw, chunk, options.clone());
            assert_eq!(got.len(), expected.len(), "{} events, chunk {chunk}", raw.display());
            assert!(got == expected, "{} differs, chunk {chunk}", raw.display());
        }
        let reader = Reader::open(raw.to_str().unwrap(), options).unwrap();
        assert_eq!(reader.width(), width);
        let _ = Monotonic::Clamp;
    }
}
