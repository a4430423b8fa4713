//! The shared clock: ticks `T_k`, their reference span, and the minimum-step advance.

/// Tick bookkeeping of SPEC.md section 3. All patches share it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// `t_start`: the first event's timestamp, or the caller's `t0`.
    pub start: i64,
    /// `k` of the pending tick.
    pub index: u64,
    /// `T_k`, the pending tick (exclusive end of window k).
    pub next: i64,
    /// `T_{k-1}` (`t_start` for k = 0).
    pub previous: i64,
}

impl Clock {
    /// `T_prev = t_start`, `T_0 = t_start + dt_min`.
    pub fn new(start: i64, dt_min: i64) -> Self {
        Clock { start, index: 0, next: start + dt_min, previous: start }
    }

    /// `R = min(t_ref, T_k - t_start)`: the reference span of the pending tick.
    pub fn reference_span(&self, t_ref: i64) -> i64 {
        t_ref.min(self.next - self.start)
    }

    /// `T_{k+1} = T_k + min G`: the smallest window, so no patch skips an event.
    pub fn advance(&mut self, min_step: i64) {
        self.previous = self.next;
        self.next += min_step;
        self.index += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_span_grows_then_saturates() {
        let mut clock = Clock::new(100, 10);
        assert_eq!((clock.next, clock.previous), (110, 100));
        assert_eq!(clock.reference_span(25), 10);
        clock.advance(30);
        assert_eq!((clock.index, clock.next, clock.previous), (1, 140, 110));
        assert_eq!(clock.reference_span(25), 25);
    }
}
