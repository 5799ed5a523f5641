//! The music stage on real tracks, against librosa 0.11's numbers (`data/reference/`,
//! `../shared/reference/librosa/`) and the game charts' tempo, plus damaged and unusual input.

mod common;

use std::path::{Path, PathBuf};

use choreo::music::decode::{load_mono, resample, write_wav_i16};
use choreo::music::midi::dominant_bpm;
use choreo::music::{MusicAnalysis, MusicSettings, analyze_file, bar_rms_mean};
use choreo::rhythm::beat_f_measure;

const RATE: u32 = 22050;
const HOP: f64 = 512.0;

fn shared_music() -> Option<PathBuf> {
    let dir = common::repo("../shared/data/music");
    if dir.is_dir() && common::repo("../shared/reference/librosa").is_dir() {
        Some(dir)
    } else {
        eprintln!("note: ../shared/data/music or ../shared/reference/librosa is missing: skipping");
        None
    }
}

/// librosa's numbers for one track.
struct Reference {
    tempo_bpm: f64,
    beats_s: Vec<f64>,
    /// (start_s, end_s, rms_mean) per bar.
    bars: Vec<(f64, f64, f64)>,
    duration_s: f64,
}

fn reference(path: &Path) -> Reference {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let f = |x: &serde_json::Value| x.as_f64().unwrap();
    Reference {
        tempo_bpm: f(&v["tempo_bpm"]),
        beats_s: v["beat_times_s"].as_array().unwrap().iter().map(f).collect(),
        bars: v["bar_rms_mean"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| (f(&b["start_s"]), f(&b["end_s"]), f(&b["rms_mean"])))
            .collect(),
        duration_s: f(&v["duration_s"]),
    }
}

/// librosa's beat times are frame times rounded to 5 decimals: put them back on the frame grid
/// so that the `[start, end)` selection picks exactly librosa's frames.
fn snap(t: f64) -> f64 {
    (t * RATE as f64 / HOP).round() * HOP / RATE as f64
}

/// What one track gives against its reference.
struct Comparison {
    ours_bpm: f64,
    ref_bpm: f64,
    tempo_err: f64,
    f: f64,
    /// Worst relative bar RMS error, and over how many bars.
    max_rms_err: f64,
    bars: usize,
}

fn compare(a: &MusicAnalysis, r: &Reference) -> Comparison {
    // Bars exactly as the reference script: k in range(0, len(beats) - 4, 4).
    let beats = &r.beats_s;
    let mut k = 0;
    let mut ours_bars = Vec::new();
    while k + 4 < beats.len() {
        ours_bars.push(bar_rms_mean(&a.rms, RATE, snap(beats[k]), snap(beats[k + 4])));
        k += 4;
    }
    assert_eq!(ours_bars.len(), r.bars.len(), "{}: bar count from librosa's beats", a.path);
    let mut max_rms_err: f64 = 0.0;
    for (i, (ours, (lo, hi, want))) in ours_bars.iter().zip(&r.bars).enumerate() {
        assert!((snap(*lo) - lo).abs() < 1e-5 && (snap(*hi) - hi).abs() < 1e-5, "bar {i} is not on the frame grid");
        max_rms_err = max_rms_err.max((ours - want).abs() / want.max(1e-9));
    }
    Comparison {
        ours_bpm: a.tempo_bpm,
        ref_bpm: r.tempo_bpm,
        tempo_err: (a.tempo_bpm - r.tempo_bpm).abs() / r.tempo_bpm,
        f: beat_f_measure(&r.beats_s, &a.beats_s, 0.07, 5.0),
        max_rms_err,
        bars: ours_bars.len(),
    }
}

fn print_table(rows: &[(String, Comparison)]) {
    println!(
        "{:<55} {:>8} {:>8} {:>7} {:>6} {:>5} {:>9}",
        "track", "ours", "librosa", "err %", "F", "bars", "RMS err %"
    );
    for (name, c) in rows {
        println!(
            "{name:<55} {:>8.2} {:>8.2} {:>7.2} {:>6.3} {:>5} {:>9.3}",
            c.ours_bpm,
            c.ref_bpm,
            100.0 * c.tempo_err,
            c.f,
            c.bars,
            100.0 * c.max_rms_err
        );
    }
}

fn analyze(path: &Path) -> MusicAnalysis {
    analyze_file(path, &MusicSettings::default()).unwrap_or_else(|e| panic!("{e}"))
}

// ---------------------------------------------------------------------------------------------
// Against librosa
// ---------------------------------------------------------------------------------------------

#[test]
fn bundled_tracks_match_librosa_tempo_beats_and_bar_rms() {
    let mut rows = Vec::new();
    for name in ["Kevin_MacLeod_-_Vibe_Ace.hq.ogg", "hr-savino-caribbean.ogg"] {
        let a = analyze(&common::repo(&format!("data/music/{name}")));
        let r = reference(&common::repo(&format!("data/reference/{name}.json")));
        assert!((a.duration_s - r.duration_s).abs() < 0.01, "{name}: duration {} vs {}", a.duration_s, r.duration_s);
        // Our own bars: 5 beats each, inside the track, RMS in range.
        assert!(a.bars.len() >= 20, "{name}: {} bars", a.bars.len());
        for b in &a.bars {
            assert_eq!(b.beats_s.len(), 5);
            assert!(b.start_s < b.end_s && b.end_s <= a.duration_s);
            assert!(b.rms_mean > 0.0 && b.rms_mean < 1.0);
        }
        let c = compare(&a, &r);
        rows.push((name.to_string(), c));
    }
    print_table(&rows);
    for (name, c) in &rows {
        assert!(c.tempo_err <= 0.02, "{name}: tempo {:.2} vs librosa {:.2}", c.ours_bpm, c.ref_bpm);
        assert!(c.f >= 0.90, "{name}: beat F-measure {:.3}", c.f);
        assert!(c.max_rms_err <= 0.01, "{name}: bar RMS off by {:.3}%", 100.0 * c.max_rms_err);
    }
}

#[test]
fn all_shipped_tracks_match_librosa() {
    let Some(dir) = shared_music() else { return };
    let mut rows = Vec::new();
    let mut refs: Vec<PathBuf> =
        std::fs::read_dir(common::repo("../shared/reference/librosa")).unwrap().map(|e| e.unwrap().path()).collect();
    refs.sort();
    for rp in refs {
        let name = rp.file_name().unwrap().to_string_lossy().trim_end_matches(".json").to_string();
        let audio = dir.join(name.replace("__", "/"));
        assert!(audio.is_file(), "{} has no audio at {}", rp.display(), audio.display());
        let a = analyze(&audio);
        let r = reference(&rp);
        assert!(
            (a.duration_s - r.duration_s).abs() < 0.05,
            "{name}: duration {} vs librosa {}",
            a.duration_s,
            r.duration_s
        );
        rows.push((name, compare(&a, &r)));
    }
    print_table(&rows);
    assert_eq!(rows.len(), 8, "8 shipped tracks");
    let tempo_ok = rows.iter().filter(|(_, c)| c.tempo_err <= 0.02).count();
    let mean_f = rows.iter().map(|(_, c)| c.f).sum::<f64>() / rows.len() as f64;
    println!("tempo within 2%: {tempo_ok} of {}; mean F {mean_f:.3}", rows.len());
    assert!(tempo_ok >= 7, "tempo within 2% on only {tempo_ok} of 8");
    assert!(mean_f >= 0.90, "mean beat F-measure {mean_f:.3}");
    for (name, c) in &rows {
        assert!(c.max_rms_err <= 0.01, "{name}: a bar's RMS is off by {:.3}%", 100.0 * c.max_rms_err);
    }
}

#[test]
fn game_chart_songs_tempo_matches_the_chart() {
    let Some(dir) = shared_music() else { return };
    let mut failures = Vec::new();
    for song in ["war_of_freedom", "metal_madness"] {
        let folder = dir.join("fretsonfire-songs-sectoid").join(song);
        let chart = dominant_bpm(&folder.join("notes.mid")).unwrap();
        let a = analyze(&folder.join("song.ogg"));
        let r = reference(&common::repo(&format!(
            "../shared/reference/librosa/fretsonfire-songs-sectoid__{song}__song.ogg.json"
        )));
        let span = a.beats_s.last().unwrap() - a.beats_s[0];
        let beat_rate = 60.0 * (a.beats_s.len() - 1) as f64 / span;
        let err = (a.tempo_bpm - chart).abs() / chart;
        println!(
            "{song:<16} chart {chart:>7.2}  ours {:>7.2} ({:+.2}%)  librosa {:>7.2}  our beats' mean rate {beat_rate:>7.2} ({:+.2}%)",
            a.tempo_bpm,
            100.0 * (a.tempo_bpm - chart) / chart,
            r.tempo_bpm,
            100.0 * (beat_rate - chart) / chart
        );
        assert!(
            (chart - if song == "war_of_freedom" { 140.0 } else { 150.0 }).abs() < 0.01,
            "{song}: chart tempo {chart}"
        );
        if err > 0.02 {
            failures.push(format!(
                "{song}: tempo {:.2} BPM is {:.2}% from the chart's {chart:.2}",
                a.tempo_bpm,
                100.0 * err
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("; "));
}

// ---------------------------------------------------------------------------------------------
// Damaged and unusual input: a clear error naming the file, or a correct result
// ---------------------------------------------------------------------------------------------

/// The analysis, or the error's message (which must name the file).
fn analyze_or_message(path: &Path) -> Result<MusicAnalysis, String> {
    analyze_file(path, &MusicSettings::default()).map_err(|e| {
        let msg = e.to_string();
        assert!(msg.contains(&path.display().to_string()), "the error must name the file: {msg}");
        msg
    })
}

/// A 120 BPM click track: a 1 kHz burst of 30 ms, decaying, every 0.5 s from 0.25 s.
fn click_track(rate: u32, seconds: f64) -> (Vec<f32>, Vec<f64>) {
    let n = (rate as f64 * seconds) as usize;
    let mut y = vec![0.0f32; n];
    let mut clicks = Vec::new();
    let mut t = 0.25;
    while t + 0.05 < seconds {
        clicks.push(t);
        let start = (t * rate as f64) as usize;
        for i in 0..(0.03 * rate as f64) as usize {
            let s = i as f64 / rate as f64;
            y[start + i] = (0.8 * (-s / 0.008).exp() * (2.0 * std::f64::consts::PI * 1000.0 * s).sin()) as f32;
        }
        t += 0.5;
    }
    (y, clicks)
}

#[test]
fn truncated_ogg_analyses_the_first_part_or_says_which_file() {
    let tmp = tempfile::tempdir().unwrap();
    let full = common::repo("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg");
    let bytes = std::fs::read(&full).unwrap();
    let cut = tmp.path().join("half.ogg");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    // The decoder keeps what it decoded: about the first half of the 61.5 s track, flagged as
    // truncated, its beats those of the whole track's first half.
    let a = analyze_or_message(&cut).unwrap_or_else(|msg| panic!("a truncated Ogg must analyse its first part: {msg}"));
    assert!(a.truncated, "a cut file must be reported as truncated");
    assert!(a.duration_s > 20.0 && a.duration_s < 45.0, "duration {}", a.duration_s);
    assert!((a.tempo_bpm - 129.199).abs() / 129.199 < 0.02, "tempo {}", a.tempo_bpm);
    let r = reference(&common::repo("data/reference/Kevin_MacLeod_-_Vibe_Ace.hq.ogg.json"));
    let head: Vec<f64> = r.beats_s.iter().cloned().filter(|&t| t < a.duration_s - 3.0).collect();
    let est: Vec<f64> = a.beats_s.iter().cloned().filter(|&t| t < a.duration_s - 3.0).collect();
    let f = beat_f_measure(&head, &est, 0.07, 5.0);
    assert!(f >= 0.9, "beats of the first part: F {f:.3}");
    eprintln!("truncated Ogg: {:.2} s analysed, tempo {:.2}, F {f:.3}", a.duration_s, a.tempo_bpm);
    // A few bytes only: a clear error.
    let stub = tmp.path().join("stub.ogg");
    std::fs::write(&stub, &bytes[..200]).unwrap();
    let msg = analyze_or_message(&stub).expect_err("200 bytes of Ogg hold no audio");
    assert!(msg.contains("stub.ogg"), "{msg}");
}

#[test]
fn a_text_file_named_ogg_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("notes.ogg");
    std::fs::write(&p, "These are not the samples you are looking for.\n".repeat(100)).unwrap();
    let msg = analyze_or_message(&p).expect_err("text is not audio");
    assert!(msg.contains("not a recognised audio file") || msg.contains("decod"), "{msg}");
    // An empty file too.
    let e = tmp.path().join("empty.ogg");
    std::fs::write(&e, b"").unwrap();
    analyze_or_message(&e).expect_err("an empty file is not audio");
    // And a missing one.
    let m = tmp.path().join("missing.ogg");
    let msg = analyze_or_message(&m).expect_err("a missing file is an error");
    assert!(msg.contains("cannot read"), "{msg}");
}

#[test]
fn ten_seconds_of_silence_give_no_beats() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("silence.wav");
    write_wav_i16(&p, &vec![0.0f32; 10 * RATE as usize], RATE, 1).unwrap();
    match analyze_or_message(&p) {
        Ok(a) => {
            assert!((a.duration_s - 10.0).abs() < 1e-6, "duration {}", a.duration_s);
            assert!(a.beats_s.is_empty(), "silence has no beats: {:?}", &a.beats_s[..a.beats_s.len().min(5)]);
            assert!(a.bars.is_empty());
            assert!(a.tempo_bpm.is_finite());
            assert!(a.rms.iter().all(|&v| v == 0.0));
        }
        Err(msg) => panic!("silence is valid audio and must analyse: {msg}"),
    }
}

#[test]
fn a_two_second_clip_analyses_with_fewer_than_four_bars() {
    let tmp = tempfile::tempdir().unwrap();
    let audio = load_mono(&common::repo("data/music/Kevin_MacLeod_-_Vibe_Ace.hq.ogg")).unwrap();
    let p = tmp.path().join("clip.wav");
    write_wav_i16(&p, &audio.samples[10 * RATE as usize..12 * RATE as usize], RATE, 1).unwrap();
    let a = analyze_or_message(&p).expect("a 2 s clip analyses");
    assert!((a.duration_s - 2.0).abs() < 1e-6);
    assert!(a.bars.len() < 4, "{} bars in 2 s", a.bars.len());
    assert!(a.tempo_bpm.is_finite() && a.tempo_bpm >= 0.0);
    for w in a.beats_s.windows(2) {
        assert!(w[1] > w[0]);
    }
    assert!(a.beats_s.iter().all(|&t| (0.0..=2.0).contains(&t)), "{:?}", a.beats_s);
    for b in &a.bars {
        assert!(b.rms_mean.is_finite() && b.end_s <= 2.0);
    }
    eprintln!("2 s clip: tempo {:.2}, {} beats, {} bars", a.tempo_bpm, a.beats_s.len(), a.bars.len());
}

#[test]
fn an_8_khz_mono_wav_keeps_tempo_and_beats() {
    // The bundled Caribbean track, band-limited to 4 kHz and stored at 8 kHz. (Vibe Ace is not
    // used here: its tempogram has a near tie between lag 20 (129.2 BPM) and lag 25 (103.4 BPM),
    // 13.117 vs 13.083, which losing everything above 8 kHz already flips; librosa's algorithm,
    // which ours follows, would do the same.)
    let tmp = tempfile::tempdir().unwrap();
    let name = "hr-savino-caribbean.ogg";
    let audio = load_mono(&common::repo(&format!("data/music/{name}"))).unwrap();
    let low = resample(&audio.samples, RATE, 8000).unwrap();
    let p = tmp.path().join("8k.wav");
    write_wav_i16(&p, &low, 8000, 1).unwrap();
    let a = analyze_or_message(&p).expect("8 kHz mono analyses");
    assert_eq!(a.source_rate_hz, 8000);
    assert_eq!(a.source_channels, 1);
    assert!(!a.truncated);
    assert!((a.duration_s - audio.samples.len() as f64 / RATE as f64).abs() < 0.01, "duration {}", a.duration_s);
    let r = reference(&common::repo(&format!("data/reference/{name}.json")));
    let f = beat_f_measure(&r.beats_s, &a.beats_s, 0.07, 5.0);
    eprintln!(
        "8 kHz: tempo {:.2} (librosa at full band: {:.2}), F {f:.3}, {} bars",
        a.tempo_bpm,
        r.tempo_bpm,
        a.bars.len()
    );
    assert!((a.tempo_bpm - r.tempo_bpm).abs() / r.tempo_bpm <= 0.02, "tempo {}", a.tempo_bpm);
    assert!(f >= 0.9, "F {f:.3}");
    assert!(a.bars.len() >= 25, "{} bars", a.bars.len());
}

#[test]
fn a_96_khz_six_channel_click_track_reads_at_120_bpm() {
    let tmp = tempfile::tempdir().unwrap();
    let rate = 96_000;
    let (click, times) = click_track(rate, 20.0);
    // Six channels, interleaved: the click at different levels, the LFE channel (3) silent.
    let gains = [1.0f32, 0.8, 0.6, 0.0, 0.4, 0.2];
    let mut inter = Vec::with_capacity(click.len() * 6);
    for &v in &click {
        for g in gains {
            inter.push(v * g);
        }
    }
    let p = tmp.path().join("click_96k_6ch.wav");
    write_wav_i16(&p, &inter, rate, 6).unwrap();
    let a = analyze_or_message(&p).expect("96 kHz 6-channel analyses");
    assert_eq!(a.source_rate_hz, rate);
    assert_eq!(a.source_channels, 6);
    assert!((a.duration_s - 20.0).abs() < 0.01, "duration {}", a.duration_s);
    let f = beat_f_measure(&times, &a.beats_s, 0.07, 5.0);
    let beat_rate = 60.0 * (a.beats_s.len() - 1) as f64 / (a.beats_s.last().unwrap() - a.beats_s[0]);
    eprintln!(
        "96 kHz x 6: tempo {:.2}, {} beats, F {f:.3}, the beats' mean rate {beat_rate:.2} BPM",
        a.tempo_bpm,
        a.beats_s.len()
    );
    assert!(f >= 0.95, "beats on the clicks: F {f:.3}");
    assert!((beat_rate - 120.0).abs() / 120.0 <= 0.02, "the beats' mean rate {beat_rate}");
    // The mix is the channel mean: a click's peak level is mean(gains) * 0.8 at most.
    let peak = a.waveform_max.iter().cloned().fold(0.0f32, f32::max);
    assert!(peak > 0.2 && peak < 0.8 * 0.5 + 0.02, "peak {peak}");
    // The tempo itself, as the issue asks: within 2% of 120.
    assert!(
        (a.tempo_bpm - 120.0).abs() / 120.0 <= 0.02,
        "tempo {:.2} BPM is {:.2}% from the click track's 120",
        a.tempo_bpm,
        100.0 * (a.tempo_bpm - 120.0).abs() / 120.0
    );
}

/// The analysis cache: a hit returns what is stored (shown by planting a value), and any change
/// of content, of settings, or a damaged entry gives a fresh analysis, never a stale one.
#[test]
fn the_music_cache_is_used_and_invalidated_by_content_and_settings() {
    use choreo::music::cache::analyze_cached;
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("cache");
    let track = tmp.path().join("track.ogg");
    std::fs::copy(common::vibe_ace(), &track).unwrap();
    let settings = MusicSettings::default();
    let first = analyze_cached(&track, &settings, Some(&cache)).unwrap();
    let plain = analyze_file(&track, &settings).unwrap();
    assert_eq!(first.beats_s, plain.beats_s);
    let entries = || -> Vec<std::path::PathBuf> {
        let mut v: Vec<_> = std::fs::read_dir(cache.join("music"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with('.'))
            .collect();
        v.sort();
        v
    };
    assert_eq!(entries().len(), 1, "one entry per (content, settings)");
    // A hit reads the entry: plant a tempo and get it back.
    let entry = entries()[0].clone();
    let mut planted: MusicAnalysis = choreo::music::cache::decode_entry(&std::fs::read(&entry).unwrap()).unwrap();
    planted.tempo_bpm = 77.0;
    // The bare postcard an older build wrote is not read: analysed again.
    std::fs::write(&entry, postcard::to_allocvec(&planted).unwrap()).unwrap();
    assert_ne!(analyze_cached(&track, &settings, Some(&cache)).unwrap().tempo_bpm, 77.0, "an unframed entry was read");
    std::fs::write(&entry, choreo::music::cache::encode_entry(&planted).unwrap()).unwrap();
    assert_eq!(analyze_cached(&track, &settings, Some(&cache)).unwrap().tempo_bpm, 77.0, "the cache was not read");
    // Other settings: another entry, a fresh analysis.
    let three = MusicSettings { beats_per_bar: 3, ..MusicSettings::default() };
    let a3 = analyze_cached(&track, &three, Some(&cache)).unwrap();
    assert_ne!(a3.tempo_bpm, 77.0);
    assert_eq!(a3.bars[0].beats_s.len(), 4, "bars of 3 beats");
    assert_eq!(entries().len(), 2);
    // Other content under the same path: a fresh analysis, not the planted one.
    std::fs::copy(common::caribbean(), &track).unwrap();
    let other = analyze_cached(&track, &settings, Some(&cache)).unwrap();
    assert_ne!(other.tempo_bpm, 77.0);
    assert_eq!(other.beats_s, analyze_file(&track, &settings).unwrap().beats_s);
    assert_eq!(entries().len(), 3);
    // A damaged entry is analysed again and rewritten.
    std::fs::copy(common::vibe_ace(), &track).unwrap();
    std::fs::write(&entry, b"not postcard").unwrap();
    let again = analyze_cached(&track, &settings, Some(&cache)).unwrap();
    assert_eq!(again.beats_s, plain.beats_s);
    assert!(
        choreo::music::cache::decode_entry(&std::fs::read(&entry).unwrap()).is_ok(),
        "the damaged entry is rewritten"
    );
    // The same content elsewhere is a hit, reported under its own path.
    let copy = tmp.path().join("copy.ogg");
    std::fs::copy(common::vibe_ace(), &copy).unwrap();
    assert_eq!(analyze_cached(&copy, &settings, Some(&cache)).unwrap().path, copy.display().to_string());
    assert_eq!(entries().len(), 3);
}

/// The overlapped analysis (decoding on a second thread, resampling and frame features as the
/// samples arrive) against the one-pass analysis of the fully decoded track: bit-identical
/// onsets, RMS, beats, tempo and bars on the bundled tracks and, where `../shared` is present,
/// all 8 shipped tracks.
#[test]
fn the_overlapped_analysis_is_the_one_pass_analysis_bit_for_bit() {
    let mut tracks = vec![common::vibe_ace(), common::caribbean()];
    if let Some(shared) = common::shared() {
        let v = common::music_tracks_under(&shared);
        assert!(v.len() >= 8, "{v:?}");
        tracks = v;
    }
    let settings = MusicSettings::default();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for t in &tracks {
        let overlapped = analyze_file(t, &settings).unwrap();
        let audio = load_mono(t).unwrap();
        let one_pass = choreo::music::analyze_samples(&audio, t, overlapped.content_hash.clone(), &settings).unwrap();
        let name = t.display();
        assert_eq!(bits(&overlapped.onset), bits(&one_pass.onset), "{name}: onset");
        assert_eq!(bits(&overlapped.rms), bits(&one_pass.rms), "{name}: rms");
        assert_eq!(
            (bits(&overlapped.waveform_min), bits(&overlapped.waveform_max)),
            (bits(&one_pass.waveform_min), bits(&one_pass.waveform_max)),
            "{name}: envelope"
        );
        assert_eq!(overlapped.beats_s, one_pass.beats_s, "{name}: beats");
        assert_eq!(overlapped.tempo_bpm.to_bits(), one_pass.tempo_bpm.to_bits(), "{name}: tempo");
        assert_eq!(overlapped.bars, one_pass.bars, "{name}: bars");
        assert_eq!((overlapped.duration_s, overlapped.truncated), (one_pass.duration_s, one_pass.truncated), "{name}");
    }
}

/// The streaming resampler and frame features, fed in pieces of awkward sizes, give what one
/// call gives.
#[test]
fn streaming_resampler_and_frames_match_one_pass() {
    let audio = choreo::music::decode::decode_file(&common::vibe_ace()).unwrap();
    let x = &audio.mono[..audio.mono.len().min(600_000)];
    let whole = resample(x, audio.sample_rate_hz, 22050).unwrap();
    let mut rs = choreo::music::decode::StreamResampler::new(audio.sample_rate_hz, 22050).unwrap();
    let mut frames = choreo::music::features::FrameStream::new(22050);
    let mut pos = 0;
    for (k, size) in [1usize, 7, 1000, 16384, 16385, 3, 50_000, 123_457].iter().cycle().enumerate() {
        if pos >= x.len() {
            break;
        }
        let end = (pos + size).min(x.len());
        rs.push(&x[pos..end]).unwrap();
        let stable = rs.stable();
        assert!(
            stable.iter().zip(&whole).all(|(a, b)| a.to_bits() == b.to_bits()),
            "piece {k}: a stable sample changed"
        );
        frames.push(stable);
        pos = end;
    }
    let streamed = rs.finish().unwrap();
    assert!(streamed.len() == whole.len() && streamed.iter().zip(&whole).all(|(a, b)| a.to_bits() == b.to_bits()));
    let one = choreo::music::features::frame_features(&whole, 22050);
    let f = frames.finish(&whole);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&f.onset), bits(&one.onset));
    assert_eq!(bits(&f.low_db), bits(&one.low_db));
    // RMS and the envelope, summed and taken hop by hop as the pieces came, against the direct
    // computations on the whole track.
    assert_eq!(bits(&f.rms), bits(&choreo::music::features::frame_rms(&whole, 2048, 512)), "rms");
    let hop = choreo::music::features::HOP;
    let lo: Vec<f32> = whole.chunks(hop).map(|c| c.iter().copied().fold(f32::MAX, f32::min)).collect();
    let hi: Vec<f32> = whole.chunks(hop).map(|c| c.iter().copied().fold(f32::MIN, f32::max)).collect();
    assert_eq!((bits(&f.waveform_min), bits(&f.waveform_max)), (bits(&lo), bits(&hi)), "envelope");
}
