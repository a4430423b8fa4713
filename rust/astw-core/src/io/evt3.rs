//! EVT 3.0 (Metavision `.raw`): 16-bit little-endian words, the type in bits 12-15, decoded
//! by the rules of the vendor's open decoder:
//! EVT_ADDR_Y (0x0) sets y; EVT_ADDR_X (0x2) is one event at x (bits 0-10), polarity bit 11;
//! VECT_BASE_X (0x3) sets the base x and polarity; VECT_12 (0x4) / VECT_8 (0x5) are events at
//! base + i for each set bit i of their mask, then advance the base by 12 / 8;
//! EVT_TIME_LOW (0x6) and EVT_TIME_HIGH (0x8) hold 12 bits each: t = high << 12 | low.
//! A TIME_HIGH that changes resets the low bits to 0 until the next TIME_LOW; one that drops
//! by 2048 or more counts a wrap of the 24-bit clock. Other types (triggers 0xA, vendor words
//! 0xE, continuations 0x7 and 0xF) are skipped.

use super::{Decode, EmitError, Records, Sink};

#[derive(Debug, Default)]
pub struct Evt3 {
    y: u32,
    base_x: u32,
    polarity: u8,
    time_high: i64,
    time_low: i64,
    wraps: i64,
}

impl Evt3 {
    #[inline]
    fn time(&self) -> i64 {
        self.wraps + (self.time_high << 12 | self.time_low)
    }

    #[inline]
    fn vector<R: Records>(&mut self, mask: u32, bits: u32, sink: &mut Sink<'_, R>) -> Result<(), EmitError> {
        let t = self.time();
        let mut rest = mask;
        while rest != 0 {
            let bit = rest.trailing_zeros();
            sink.emit(self.base_x + bit, self.y, t, self.polarity)?;
            rest &= rest - 1;
        }
        self.base_x += bits;
        Ok(())
    }
}

impl Decode for Evt3 {
    fn decode<R: Records>(
        &mut self,
        bytes: &[u8],
        offset: u64,
        sink: &mut Sink<'_, R>,
        wanted: usize,
    ) -> Result<usize, (u64, EmitError)> {
        let mut used = 0;
        for word in bytes.chunks_exact(2) {
            let word = u32::from(u16::from_le_bytes([word[0], word[1]]));
            let at = |error| (offset + used as u64, error);
            match word >> 12 {
                0x0 => self.y = word & 0x7FF,
                0x2 => {
                    let t = self.time();
                    sink.emit(word & 0x7FF, self.y, t, ((word >> 11) & 1) as u8).map_err(at)?;
                }
                0x3 => {
                    self.base_x = word & 0x7FF;
                    self.polarity = ((word >> 11) & 1) as u8;
                }
                0x4 => self.vector(word & 0xFFF, 12, sink).map_err(at)?,
                0x5 => self.vector(word & 0xFF, 8, sink).map_err(at)?,
                0x6 => self.time_low = i64::from(word & 0xFFF),
                0x8 => {
                    let high = i64::from(word & 0xFFF);
                    if self.time_high - high >= 2048 {
                        self.wraps += 1 << 24;
                    }
                    if high != self.time_high {
                        self.time_low = 0;
                    }
                    self.time_high = high;
                }
                _ => {}
            }
            used += 2;
            if sink.emitted >= wanted || sink.past_end {
                break;
            }
        }
        Ok(used)
    }

    fn word(&self) -> usize {
        2
    }
}
