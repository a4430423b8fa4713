//! EVT 2.0 (Metavision `.raw`): 32-bit little-endian words, the type in bits 28-31.
//! CD_OFF (0x0) / CD_ON (0x1): timestamp low 6 bits in 22-27, x in 11-21, y in 0-10.
//! EVT_TIME_HIGH (0x8): the timestamp's upper 28 bits. Other types (external triggers 0xA,
//! vendor words 0xE, continuations 0xF) carry no CD event and are skipped, as the format says.
//! Words before the stream's first TIME_HIGH have no time base and are skipped too, as
//! Prophesee's decoder (OpenEB) skips them.

use super::{Batcher, Decode, EmitError, Raw, Records, Sink, BATCH};

#[derive(Debug, Default)]
pub struct Evt2 {
    /// Whether a TIME_HIGH has been seen.
    timed: bool,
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
        // The hot loop keeps its state in locals and stores every word as a candidate event,
        // counting it only if it is one: no branch on the word's kind for CD events.
        let (mut time_high, mut wraps) = (self.time_high, self.wraps);
        let mut out = Batcher::new(sink, offset, wanted, 1);
        let (mut batch, mut len) = ([Raw::default(); BATCH], 0);
        let mut used = bytes.len() / 4 * 4;
        let words = bytes.as_chunks::<4>().0;
        let first = if self.timed { 0 } else { words.iter().position(|w| w[3] >> 4 == 0x8).unwrap_or(words.len()) };
        let timed = self.timed || first < words.len();
        for (i, &word) in words.iter().enumerate().skip(first) {
            let word = u32::from_le_bytes(word);
            let kind = word >> 28;
            let t = wraps + (time_high << 6 | i64::from((word >> 22) & 0x3F));
            batch[len] = Raw { t, x: (word >> 11) & 0x7FF, y: word & 0x7FF, at: 4 * i as u32, p: kind as u8 };
            len += usize::from(kind < 2);
            if kind == 0x8 {
                let high = i64::from(word & 0x0FFF_FFFF);
                if time_high - high > 1 << 27 {
                    wraps += 1 << 34;
                }
                time_high = high;
            } else if len >= out.limit {
                // Only an event can fill the chunk or pass the time range.
                let stop = out.take(&batch[..len])?;
                len = 0;
                if stop {
                    used = 4 * (i + 1);
                    break;
                }
            }
        }
        out.take(&batch[..len])?;
        (self.timed, self.time_high, self.wraps) = (timed, time_high, wraps);
        Ok(used)
    }

    fn word(&self) -> usize {
        4
    }
}
