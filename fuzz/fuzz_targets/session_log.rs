//! The session log reader (JSON lines, a torn last line, formats) and the replay's rounds
//! read from it.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(log) = choreo::session::log::parse_log(text, std::path::Path::new("fuzz.jsonl")) {
        let _ = log.rounds();
    }
});
