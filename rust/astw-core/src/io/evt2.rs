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
        let mut used = 0;
        for word in bytes.chunks_exact(4) {
            let word = u32::from_le_bytes([word[0], word[1], word[2], word[3]]);
            used += 4;
            match word >> 28 {
                kind @ (0x0 | 0x1) => {
                    let t = self.wraps + (self.time_high << 6 | i64::from((word >> 22) & 0x3F));
                    let (x, y) = ((word >> 11) & 0x7FF, word & 0x7FF);
                    sink.emit(x, y, t, kind as u8).map_err(|error| (offset + used as u64 - 4, error))?;
                    // Only an event can fill the chunk or pass the time range.
                    if sink.emitted >= wanted || sink.past_end {
                        break;
                    }
                }
                0x8 => {
                    let high = i64::from(word & 0x0FFF_FFFF);
                    if self.time_high - high > 1 << 27 {
                        self.wraps += 1 << 34;
                    }
                    self.time_high = high;
                }
                _ => {}
            }
        }
        Ok(used)
    }

    fn word(&self) -> usize {
        4
    }
}
