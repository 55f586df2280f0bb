//! Replays the committed fuzz corpora (`fuzz/corpus/<target>/`) through the same oracles the
//! fuzz targets use, so CI checks every seed and every past finding on stable Rust without
//! cargo-fuzz. Files named `regression-*` are inputs a fuzzer once failed on.

use std::path::PathBuf;

fn replay(target: &str, check: fn(&[u8]) -> Result<(), String>) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        let data = std::fs::read(&p).unwrap();
        if let Err(e) = check(&data) {
            panic!("{target}: {}: {e}", p.display());
        }
        n += 1;
    }
    assert!(n >= 5, "{target}: only {n} corpus files");
}

#[test]
fn clip_corpus() {
    replay("clip", tegula::oracle::check_clip);
}

#[test]
fn raster_corpus() {
    replay("raster", tegula::oracle::check_raster);
}

#[test]
fn obj_corpus() {
    replay("obj", tegula::oracle::check_obj);
}

#[test]
fn render_corpus() {
    replay("render", tegula::oracle::check_render);
}
