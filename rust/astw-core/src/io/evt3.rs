//! EVT 3.0 (Metavision `.raw`): 16-bit little-endian words, the type in bits 12-15, decoded
//! by the rules of the vendor's open decoder:
//! EVT_ADDR_Y (0x0) sets y; EVT_ADDR_X (0x2) is one event at x (bits 0-10), polarity bit 11;
//! VECT_BASE_X (0x3) sets the base x and polarity; VECT_12 (0x4) / VECT_8 (0x5) are events at
//! base + i for each set bit i of their mask, then advance the base by 12 / 8;
//! EVT_TIME_LOW (0x6) and EVT_TIME_HIGH (0x8) hold 12 bits each: t = high << 12 | low.
//! A TIME_HIGH that changes resets the low bits to 0 until the next TIME_LOW; one that drops
//! by 2048 or more counts a wrap of the 24-bit clock. Other types (triggers 0xA, vendor words
//! 0xE, continuations 0x7 and 0xF) are skipped, and so are the words before the stream's first
//! TIME_HIGH, which have no time base, as Prophesee's decoder (OpenEB) skips them.

use super::{Batcher, Decode, EmitError, Raw, Records, Sink, BATCH};

#[derive(Debug, Default, Clone, Copy)]
pub struct Evt3 {
    /// Whether a TIME_HIGH has been seen.
    timed: bool,
    y: u32,
    base_x: u32,
    polarity: u8,
    time_high: i64,
    time_low: i64,
    wraps: i64,
}

impl Decode for Evt3 {
    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)> {
        // State in locals for the word loop (written back at the end). ADDR_Y and ADDR_X, most
        // of a stream's words, share one branch: both store a candidate event, and only an
        // ADDR_X counts it.
        let Evt3 { timed, mut y, mut base_x, mut polarity, mut time_high, mut time_low, mut wraps } = *self;
        let mut t = wraps + (time_high << 12 | time_low);
        let mut out = Batcher::new(sink, offset, wanted, 12);
        let (mut batch, mut len) = ([Raw::default(); BATCH], 0);
        let mut used = bytes.len() / 2 * 2;
        let words = bytes.as_chunks::<2>().0;
        let first = if timed { 0 } else { words.iter().position(|w| w[1] >> 4 == 0x8).unwrap_or(words.len()) };
        let timed = timed || first < words.len();
        for (i, &word) in words.iter().enumerate().skip(first) {
            let word = u32::from(u16::from_le_bytes(word));
            let at = 2 * i as u32;
            let kind = word >> 12;
            if kind & !0x2 == 0 {
                let address = word & 0x7FF;
                batch[len] = Raw { t, x: address, y, at, p: ((word >> 11) & 1) as u8 };
                let event = kind == 0x2;
                len += usize::from(event);
                y = if event { y } else { address };
            } else {
                match kind {
                    0x3 => {
                        base_x = word & 0x7FF;
                        polarity = ((word >> 11) & 1) as u8;
                    }
                    0x4 | 0x5 => {
                        let (mut rest, bits) = if kind == 0x4 { (word & 0xFFF, 12) } else { (word & 0xFF, 8) };
                        while rest != 0 {
                            batch[len] = Raw { t, x: base_x + rest.trailing_zeros(), y, at, p: polarity };
                            len += 1;
                            rest &= rest - 1;
                        }
                        base_x += bits;
                    }
                    0x6 => {
                        time_low = i64::from(word & 0xFFF);
                        t = wraps + (time_high << 12 | time_low);
                    }
                    0x8 => {
                        let high = i64::from(word & 0xFFF);
                        if time_high - high >= 2048 {
                            wraps += 1 << 24;
                        }
                        if high != time_high {
                            time_low = 0;
                        }
                        time_high = high;
                        t = wraps + (time_high << 12 | time_low);
                    }
                    _ => {}
                }
            }
            if len >= out.limit {
                let stop = out.take(&batch[..len])?;
                len = 0;
                if stop {
                    used = at as usize + 2;
                    break;
                }
            }
        }
        out.take(&batch[..len])?;
        *self = Evt3 { timed, y, base_x, polarity, time_high, time_low, wraps };
        Ok(used)
    }

    fn word(&self) -> usize {
        2
    }
}
