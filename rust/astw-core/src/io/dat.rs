//! Prophesee DAT "2D" events (Gen1 automotive, N-CARS): 8-byte records, a little-endian u32
//! timestamp (µs) then a u32 with x in bits 0-13, y in bits 14-27, polarity in bits 28-31.

use super::{Batcher, Decode, EmitError, Raw, Records, Sink, BATCH};

/// Bytes per DAT event record.
pub const RECORD: usize = 8;

#[derive(Debug, Default)]
pub struct Dat {
    /// Timestamps are 32-bit: each time one drops by more than half the range, 2^32 more.
    wraps: i64,
    last_raw: Option<u32>,
}

impl Decode for Dat {
    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)> {
        let (mut wraps, mut last_raw) = (self.wraps, self.last_raw);
        let mut out = Batcher::new(sink, offset, wanted, 1);
        let (mut batch, mut len) = ([Raw::default(); BATCH], 0);
        let mut used = bytes.len() / RECORD * RECORD;
        for (i, &record) in bytes.as_chunks::<RECORD>().0.iter().enumerate() {
            let [r0, r1, r2, r3, d0, d1, d2, d3] = record;
            let (raw, data) = (u32::from_le_bytes([r0, r1, r2, r3]), u32::from_le_bytes([d0, d1, d2, d3]));
            if last_raw.is_some_and(|last| last > raw && last - raw > 1 << 31) {
                wraps += 1;
            }
            last_raw = Some(raw);
            let t = (wraps << 32) + i64::from(raw);
            let (x, y, p) = (data & 0x3FFF, (data >> 14) & 0x3FFF, u8::from((data >> 28) > 0));
            batch[len] = Raw { t, x, y, at: (RECORD * i) as u32, p };
            len += 1;
            if len >= out.limit {
                let stop = out.take(&batch[..len])?;
                len = 0;
                if stop {
                    used = RECORD * (i + 1);
                    break;
                }
            }
        }
        out.take(&batch[..len])?;
        (self.wraps, self.last_raw) = (wraps, last_raw);
        Ok(used)
    }

    fn word(&self) -> usize {
        RECORD
    }
}
