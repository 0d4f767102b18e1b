//! Whitespace-separated numeric files: TUM trajectories (`base::tum::parse_tum`), benchmark
//! relations (`eval::relations::parse_relations`) and the row parser both use
//! (`base::numeric::parse_rows`).
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.txt");
    let _ = gridslam::base::tum::parse_tum(path, text);
    let _ = gridslam::eval::relations::parse_relations(path, text);
    let _ = gridslam::base::numeric::parse_rows::<3>(path, text, "a b c");
});
