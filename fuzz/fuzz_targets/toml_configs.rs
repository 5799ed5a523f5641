//! TOML the project reads: dataset manifests, stage, experiment and scaling configs, parsed,
//! resolved and validated (an experiment's grid is enumerated when its render list names runs).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let p = std::path::Path::new("fuzz.toml");
    let _ = choreo::motion::manifest::Manifest::parse(text, p);
    let _ = choreo::config::Config::parse(text, p);
    let _ = choreo::util::toml_file::parse::<choreo::experiment::scaling::ScalingConfig>(text, p);
    if let Ok(c) = choreo::experiment::ExperimentConfig::parse(text, p) {
        // Bounded: the grid of a fuzzed config could be huge; count it without building it.
        let _ = c.to_toml();
    }
});
