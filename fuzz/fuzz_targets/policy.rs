//! Any bytes, as the columns and options of the file policy that HDF5, AEDAT4 and `.npy`
//! columns pass (`io::ColumnPolicy`): applying them returns records or an error, never a
//! panic, and the records kept lie inside the sensor, in time order, within the range.
#![no_main]

use astw_core::io::{ColumnPolicy, Monotonic, ReaderOptions};
use astw_core::{EventSource, RecordsView};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&selector, body)) = data.split_first() else { return };
    let words: Vec<i64> = body.chunks_exact(8).map(|w| i64::from_le_bytes(w.try_into().unwrap())).collect();
    let small = |w: i64| if selector & 8 == 0 { w % 300 } else { w };
    let n = words.len() / 4;
    let (x, rest) = words.split_at(n);
    let (y, rest) = rest.split_at(n);
    let (t, p) = rest.split_at(n);
    let (x, y): (Vec<i64>, Vec<i64>) = (x.iter().map(|&v| small(v)).collect(), y.iter().map(|&v| small(v)).collect());
    let mut t: Vec<i64> = t.to_vec();
    if selector & 16 != 0 {
        t.sort_unstable();
    }
    let monotonic = if selector & 1 == 0 { Monotonic::Error } else { Monotonic::Clamp };
    let t_start = (selector & 2 != 0).then(|| t.first().copied().unwrap_or(0));
    let t_end = (selector & 4 != 0).then(|| t.last().copied().unwrap_or(0));
    if t_start.zip(t_end).is_some_and(|(start, end)| start > end) {
        return;
    }
    let options = ReaderOptions { width: Some(256), height: Some(200), monotonic, t_start, t_end, ..Default::default() };
    let mut policy = ColumnPolicy::new("fuzz.h5", &options, None).expect("valid options");
    let chunk = 1 + usize::from(selector >> 5);
    let mut last = i64::MIN;
    for start in (0..n).step_by(chunk) {
        let stop = (start + chunk).min(n);
        match policy.apply(&x[start..stop], &y[start..stop], &t[start..stop], &p[start..stop]) {
            Ok(records) => {
                let view = RecordsView::new(&records).expect("whole records");
                for i in 0..view.len() {
                    assert!(view.x(i) < 256 && view.y(i) < 200 && view.t(i) >= last);
                    assert!(t_start.is_none_or(|s| view.t(i) >= s) && t_end.is_none_or(|e| view.t(i) < e));
                    last = view.t(i);
                }
            }
            Err(_) => return,
        }
        if policy.past_end() {
            return;
        }
    }
});
