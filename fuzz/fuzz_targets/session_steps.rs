//! The page's requests through the session's one `step`: each input line is `ROUTE BODY`
//! (`open {"bar": 3}`, `judge {...}`, `fix {...}`, `more`, `free`, `shortlist {...}`, `repeat {...}`,
//! `mirror {...}`, `undo`, `redo`), read with
//! the server's own body types ([`choreo::serve::action_of`]) and stepped in order on a fresh
//! session of the sample database and an 8-bar cut of Vibe Ace: any ids, any order. A step
//! may be refused (a 4xx); none may panic, and after every step the plan has one segment per
//! bar, every fixed bar keeps its segment, the mirrored bars are fixed and danced mirrored, and a
//! refused step changes neither.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn song() -> &'static choreo::session::Song {
    static SONG: OnceLock<&'static choreo::session::Song> = OnceLock::new();
    SONG.get_or_init(|| {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let dir = std::env::temp_dir().join("choreo-fuzz-session");
        let motion = root.join("data/motion/cmu-salsa-sample");
        let (manifest, manifest_path) = choreo::motion::database::resolve_manifest(&motion, None).expect("manifest");
        let inputs = choreo::motion::database::BuildInputs {
            motion_dir: motion.clone(),
            manifest,
            manifest_path,
            settings: Default::default(),
            database: Default::default(),
            independent: false,
        };
        let db = choreo::features::build_or_load(&inputs, &Default::default(), &dir.join("sample.choreodb"))
            .expect("the sample database")
            .db;
        let mut music = choreo::music::cache::analyze_cached(
            &root.join("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg"),
            &Default::default(),
            Some(&dir),
        )
        .expect("Vibe Ace");
        music.bars.truncate(8);
        Box::leak(Box::new(
            choreo::session::Song::standalone(db, music, Default::default(), Default::default()).expect("song"),
        ))
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let song = song();
    // In memory where the machine has it: every log line is synced, and a disk's sync is slow.
    let shm = std::path::Path::new("/dev/shm");
    let dir = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    let path = dir.join(format!("choreo-fuzz-{}.jsonl", std::process::id()));
    // A fresh log each time (created anew: `LogWriter::create` refuses an existing file).
    let Ok(file) = std::fs::File::create(&path) else { return };
    let mut log = choreo::session::log::LogWriter::on_file(&path, file);
    let Ok(mut s) = choreo::session::Authoring::begin(song, "fuzz", "vibe-ace", &mut log) else { return };
    for line in text.lines().take(64) {
        let (route, body) = line.split_once(' ').unwrap_or((line, ""));
        let Ok(action) = choreo::serve::action_of(route, body.as_bytes()) else { continue };
        let before = (s.fixed.clone(), s.mirrored.clone());
        let took = s.step(&mut log, action.clone()).is_ok();
        assert_eq!(s.plan.bars.len(), song.music.bars.len(), "one segment per bar after {action:?}");
        for (bar, seg) in &s.fixed {
            assert_eq!(s.plan.bars[bar.index()].segment, seg.index(), "a fixed bar keeps its segment");
        }
        for (k, b) in s.plan.bars.iter().enumerate() {
            let bar = choreo::ids::BarIndex(k);
            assert_eq!(b.mirrored, s.mirrored.contains(&bar), "bar {k} is danced mirrored as the session says");
            assert!(!b.mirrored || s.fixed.contains_key(&bar), "a mirrored bar is fixed");
        }
        if !took {
            assert_eq!(before, (s.fixed.clone(), s.mirrored.clone()), "a refused step changes nothing");
        }
    }
});
