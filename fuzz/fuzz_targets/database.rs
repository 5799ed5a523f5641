//! The motion database file reader: any bytes are an error or a database, never a panic.
//! Twice per input: the bytes as a file (the container's magic, versions, lengths and
//! checksums), and the bytes as the body of a container whose checksums are right (the
//! database and feature-table decoder behind them, which a crafted file reaches).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.choreodb");
    let _ = choreo::features::decode_database(data, path);
    let kind = choreo::util::framed::Kind {
        magic: b"CHOREODB",
        what: "choreo motion database",
        format: choreo::motion::database::FORMAT_VERSION,
    };
    // A header of the right shape (an empty key, no inputs), then the fuzzer's body.
    let framed = choreo::util::framed::write(kind, &[0, 0], data);
    let _ = choreo::features::decode_database(&framed, path);
});
