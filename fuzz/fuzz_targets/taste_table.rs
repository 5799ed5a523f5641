//! A per-segment utility table (the outside tastes' CSV: file, start frame, utility).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = choreo::search::taste_file::parse_table(std::path::Path::new("fuzz.csv"), text);
});
