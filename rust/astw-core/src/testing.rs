//! Streams the unit tests share.

use crate::{Config, EventsView};

/// A 64 x 48 scene over `span` µs: a dense blob that moves (and, `blinking`, is there
/// only every other 50 ms), over sparse noise, from a fixed-seed generator.
pub(crate) struct Scene {
    pub(crate) x: Vec<u16>,
    pub(crate) y: Vec<u16>,
    pub(crate) t: Vec<i64>,
    pub(crate) p: Vec<u8>,
}

impl Scene {
    pub(crate) fn new(span: i64, blinking: bool) -> Self {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move |modulus: u64| {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) % modulus
        };
        let mut scene = Scene { x: Vec::new(), y: Vec::new(), t: Vec::new(), p: Vec::new() };
        let mut time = 0;
        while time < span {
            time += next(40) as i64;
            let dense = next(4) != 0 && !(blinking && time / 50_000 % 2 == 1);
            let centre = (time / 20_000 % 48) as u64;
            scene.x.push(if dense { (centre + next(8)) as u16 } else { next(64) as u16 });
            scene.y.push(if dense { (20 + next(8)) as u16 } else { next(48) as u16 });
            scene.t.push(time);
            scene.p.push(next(2) as u8);
        }
        scene
    }

    pub(crate) fn len(&self) -> usize {
        self.t.len()
    }

    pub(crate) fn view(&self, range: std::ops::Range<usize>) -> EventsView<'_> {
        let Scene { x, y, t, p } = self;
        EventsView::from_slices(&x[range.clone()], &y[range.clone()], &t[range.clone()], &p[range])
    }

    /// Chunks of `size` events from `from` on.
    pub(crate) fn chunks(&self, from: usize, size: usize) -> impl Iterator<Item = EventsView<'_>> {
        (from..self.len()).step_by(size).map(move |start| self.view(start..(start + size).min(self.len())))
    }
}

/// The config the scene is made for: 30 ms windows at most.
pub(crate) fn config() -> Config {
    Config { t_ref: 30_000, dt_max: 30_000, ..Config::new(64, 48).unwrap() }
}

/// A fixed-seed xorshift generator of 64-bit words, for the tests' random inputs.
pub(crate) fn xorshift() -> impl FnMut() -> u64 {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}
