//! BVH text: the parser (pre-scan, bvh_anim, validation) must return a value or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(b) = choreo::motion::bvh::parse_bvh(data, std::path::Path::new("fuzz.bvh")) {
        // What the database does next with a parsed file: forward kinematics of a few frames.
        let frames = b.frames.min(4);
        let nc = b.skeleton.num_channels;
        let _ = choreo::motion::skeleton::forward_kinematics(
            &b.skeleton,
            &b.channels[..frames * nc],
            frames,
            0.01,
            Default::default(),
        );
    }
});
