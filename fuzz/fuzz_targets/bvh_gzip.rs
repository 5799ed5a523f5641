//! Gzipped BVH, read as `choreo` reads files (`.bvh.gz` or gzip magic): decompression is
//! bounded, and the text goes through the same parser.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = choreo::motion::bvh::parse_bvh_bytes(data, std::path::Path::new("fuzz.bvh.gz"));
});
