//! EVT 2.0 (Metavision `.raw`): 32-bit little-endian words, the type in bits 28-31.
//! CD_OFF (0x0) / CD_ON (0x1): timestamp low 6 bits in 22-27, x in 11-21, y in 0-10.
//! EVT_TIME_HIGH (0x8): the timestamp's upper 28 bits. Other types (external triggers 0xA,
//! vendor words 0xE, continuations 0xF) carry no CD event and are skipped, as the format says.

use super::{Decode, EmitError, Records, Sink};

#[derive(Debug, Default)]
pub struct Evt2 {
    time_high: i64,
    /// 34-bit timestamps wrap: each time TIME_HIGH drops by more than half its range, 2^34 more.
    wraps: i64,
}

impl Decode for Evt2 {
    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)> {
        // The hot loop keeps its state in locals (the sink's fields live behind a pointer the
        // compiler cannot keep in registers across the record stores).
        let (mut time_high, mut wraps) = (self.time_high, self.wraps);
        let mut used = 0;
        for word in bytes.chunks_exact(4) {
            let word = u32::from_le_bytes([word[0], word[1], word[2], word[3]]);
            used += 4;
            let kind = word >> 28;
            if kind < 2 {
                let t = wraps + (time_high << 6 | i64::from((word >> 22) & 0x3F));
                let (x, y) = ((word >> 11) & 0x7FF, word & 0x7FF);
                sink.emit(x, y, t, kind as u8).map_err(|error| (offset + used as u64 - 4, error))?;
                // Only an event can fill the chunk or pass the time range.
                if sink.emitted >= wanted || sink.past_end {
                    break;
                }
            } else if kind == 0x8 {
                let high = i64::from(word & 0x0FFF_FFFF);
                if time_high - high > 1 << 27 {
                    wraps += 1 << 34;
                }
                time_high = high;
            }
        }
        (self.time_high, self.wraps) = (time_high, wraps);
        Ok(used)
    }

    fn word(&self) -> usize {
        4
    }
}
