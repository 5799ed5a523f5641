//! Where the benchmarks find their data: `../shared/data` when present (the full salsa set and
//! the 8 tracks), else the bundled sample.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use choreo::motion::database::{self, BuildInputs};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn shared() -> Option<PathBuf> {
    let p = root().join("../shared/data");
    p.is_dir().then_some(p)
}

/// The motion folder and its manifest: the full salsa set when present, else the sample.
pub fn motion_dir() -> (PathBuf, Option<PathBuf>) {
    match shared() {
        Some(s) => (s.join("motion/cmu-salsa"), Some(root().join("configs/datasets/cmu-salsa.toml"))),
        None => (root().join("data/motion/cmu-salsa-sample"), None),
    }
}

/// Default build inputs for a motion folder.
pub fn build_inputs(motion: &Path, manifest: Option<&Path>) -> BuildInputs {
    let (m, mp) = database::resolve_manifest(motion, manifest).expect("manifest");
    BuildInputs {
        motion_dir: motion.to_owned(),
        manifest: m,
        manifest_path: mp,
        settings: Default::default(),
        database: Default::default(),
        independent: false,
    }
}
