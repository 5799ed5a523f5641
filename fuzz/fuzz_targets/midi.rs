//! The MIDI chart reader (tempo maps of game charts).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = choreo::music::midi::tempo_map_of(data, std::path::Path::new("fuzz.mid"));
});
