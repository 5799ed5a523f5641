//! Inputs that crashed a fuzz target (`scripts/fuzz`), one test each: each must now give a
//! clear error, with no panic anywhere (not even one caught inside).

mod common;

use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    common::root().join("tests/fixtures/fuzz").join(name)
}

/// Fails the test if anything panics while `f` runs, even where the panic would be caught.
fn no_panic<T>(f: impl FnOnce() -> T) -> T {
    // The panic hook is global: one test at a time.
    static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let panicked = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = panicked.clone();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
        eprintln!("panic: {info}");
    }));
    let r = f();
    std::panic::set_hook(previous);
    assert!(!panicked.load(std::sync::atomic::Ordering::SeqCst), "something panicked (see above)");
    r
}

/// `bvh` target: a motion value with a 20+ digit mantissa overflowed bvh_anim's float parser
/// (lexical-core 0.4, `attempt to multiply with overflow`). Refused by the pre-scan now.
#[test]
fn bvh_a_number_with_too_many_digits_is_a_syntax_error() {
    let p = fixture("bvh-lexical-mantissa-overflow.bvh");
    let bytes = std::fs::read(&p).unwrap();
    let err = no_panic(|| choreo::motion::bvh::parse_bvh(&bytes, &p)).unwrap_err().to_string();
    assert!(err.contains("bvh-lexical-mantissa-overflow.bvh:289") && err.contains("significant digits"), "{err}");
    // The digit rule on its own: 19 significant digits, short enough to pass the length rule.
    let text = String::from_utf8_lossy(&bytes);
    let head = &text[..text.find("MOTION").unwrap()];
    let small = format!("{head}MOTION\nFrames: 1\nFrame Time: 0.1234567890123456789\n0\n");
    let err = no_panic(|| choreo::motion::bvh::parse_bvh(small.as_bytes(), &p)).unwrap_err().to_string();
    assert!(err.contains("19 significant digits"), "{err}");
}

/// `midi` target: a header whose SMPTE frame-rate byte is 0x80 overflowed midly's negation.
#[test]
fn midi_an_smpte_rate_of_minus_128_is_an_error() {
    // The second: the bad header chunk follows a good one.
    for name in ["midi-smpte-minus-128.mid", "midi-smpte-minus-128-second-header.mid"] {
        let p = fixture(name);
        let bytes = std::fs::read(&p).unwrap();
        let err = no_panic(|| choreo::music::midi::tempo_map_of(&bytes, &p)).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("-128"), "{err}");
    }
}
