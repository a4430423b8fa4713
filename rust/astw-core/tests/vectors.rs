//! The spec vectors of `shared/data/vectors` (skipped when absent) and the project's own
//! vectors of the occupancy controller in `tests/vectors`, reproduced exactly.

use std::path::PathBuf;

use astw_core::{Config, Controller, EventsView, Partitioner, Window};
use serde_json::Value;

fn vectors_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/vectors");
    dir.is_dir().then_some(dir)
}

fn config_of(value: &Value) -> Config {
    let int = |key: &str| value[key].as_i64().unwrap();
    Config {
        width: int("width") as u32,
        height: int("height") as u32,
        patch_size: int("patch_size") as u32,
        gamma: value["gamma"].as_f64().unwrap(),
        t_ref: int("t_ref"),
        dt_min: int("dt_min"),
        dt_max: int("dt_max"),
        alpha: value["alpha"].as_f64().unwrap(),
        kernel: int("kernel") as u32,
        controller: value
            .get("controller")
            .map_or(Controller::Paper, |name| Controller::parse(name.as_str().unwrap()).unwrap()),
    }
}

fn column<T: TryFrom<i64>>(events: &Value, key: &str) -> Vec<T>
where
    T::Error: std::fmt::Debug,
{
    events[key].as_array().unwrap().iter().map(|v| T::try_from(v.as_i64().unwrap()).unwrap()).collect()
}

fn flat_i64(grid: &Value) -> Vec<i64> {
    grid.as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(|v| v.as_i64().unwrap()))
        .collect()
}

fn flat_f64(grid: &Value) -> Vec<f64> {
    grid.as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect()
}

fn run(vector: &Value, chunk: usize) -> Vec<Window> {
    let events = &vector["events"];
    let (x, y, t, p): (Vec<u16>, Vec<u16>, Vec<i64>, Vec<u8>) =
        (column(events, "x"), column(events, "y"), column(events, "t"), column(events, "p"));
    let mut partitioner = Partitioner::new(config_of(&vector["config"]), None).unwrap();
    let mut windows = Vec::new();
    for start in (0..t.len()).step_by(chunk) {
        let end = (start + chunk).min(t.len());
        let view = EventsView::from_slices(&x[start..end], &y[start..end], &t[start..end], &p[start..end]);
        windows.extend(partitioner.push(&view).unwrap());
    }
    windows.extend(partitioner.flush().unwrap());
    windows
}

#[test]
fn every_vector_is_reproduced_bit_for_bit() {
    let Some(dir) = vectors_dir() else {
        eprintln!("shared/data/vectors is absent: skipped");
        return;
    };
    assert_eq!(reproduce(dir), 8);
}

#[test]
fn the_occupancy_vectors_are_reproduced_bit_for_bit() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/vectors");
    assert!(reproduce(dir) >= 4);
}

/// Checks every vector of `dir` on three chunkings; returns how many there were.
fn reproduce(dir: PathBuf) -> usize {
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|extension| extension != "json") {
            continue;
        }
        let vector: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let expected = vector["windows"].as_array().unwrap();
        for chunk in [1, 7, 1 << 20] {
            let windows = run(&vector, chunk);
            assert_eq!(windows.len(), expected.len(), "{}: window count", path.display());
            for (window, want) in windows.iter().zip(expected) {
                let name = format!("{} window {}", path.display(), window.index);
                assert_eq!(window.index, want["index"].as_u64().unwrap(), "{name}");
                assert_eq!(window.t_end, want["t_end"].as_i64().unwrap(), "{name}");
                assert_eq!(window.t_prev, want["t_prev"].as_i64().unwrap(), "{name}");
                assert_eq!(window.lookback(), flat_i64(&want["lookback"]).as_slice(), "{name}");
                let density = flat_f64(&want["density"]);
                let bits = |v: &[f64]| v.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(window.density()), bits(&density), "{name}");
                let indices: Vec<i64> =
                    want["indices"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
                assert_eq!(window.with_selection(|selection| selection.indices()), indices, "{name}");
            }
        }
        checked += 1;
    }
    checked
}
