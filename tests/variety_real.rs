//! The variety experiment (`choreo variety`) on the bundled sample, end to end: its baselines
//! (random sequences, the database played back on the music), Div_k at the database's own
//! tempo beside Div_k on the music, the per-track table, and the music band of `[synthesis]`.

mod common;

use choreo::experiment::variety::{self, PLAYBACK, RANDOM, VarietyConfig};
use choreo::synthesis::{self, SynthesisSettings};

fn config(cache: &std::path::Path) -> VarietyConfig {
    let toml = format!(
        "[paths]\ncache_dir = \"{}\"\n\n[variety]\nname = \"variety-sample\"\nmotion = \"{}\"\nmusic = [\"{}\", \
        \"{}\"]\nseeds = [0, 1, 2]\nfixed_bars = 2\nbootstrap_draws = 200\n\n\
         [[variety.points]]\nname = \"off\"\n\n[[variety.points]]\nname = \"cap2\"\nmax_take_run = \
             2\n\n[[variety.points]]\nname = \"cap2+band\"\nmax_take_run = 2\nmusic_band = 0.3\n",
        cache.display(),
        common::sample_motion().display(),
        common::vibe_ace().display(),
        common::caribbean().display()
    );
    let path = cache.join("variety.toml");
    std::fs::write(&path, toml).unwrap();
    VarietyConfig::load(&path).unwrap()
}

#[test]
fn the_variety_experiment_measures_its_points_against_the_database_played_back() {
    let tmp = tempfile::tempdir().unwrap();
    let config = config(tmp.path());
    let result = variety::run(&config).unwrap();
    assert!(result.skipped.is_empty(), "{:?}", result.skipped);
    let names: Vec<&str> = result.points.iter().map(|p| p.point.as_str()).collect();
    assert_eq!(names, ["off", "cap2", "cap2+band", RANDOM, PLAYBACK]);
    // 5 groups x 2 tracks x 3 seeds.
    assert_eq!(result.dances.len(), 30);
    let point = |name: &str| result.points.iter().find(|p| p.point == name).unwrap();
    for p in &result.points {
        assert_eq!(p.measures["div_k"].n, 3, "{}: one value per seed", p.point);
        assert!(p.measures["div_k_own_tempo"].mean.is_finite(), "{}", p.point);
    }

    // The database played back: mostly successors, long replays (longer than the cap allows).
    let playback = point(PLAYBACK);
    assert!(playback.measures["successor_share"].mean > 0.6, "playback: {:?}", playback.measures["successor_share"]);
    assert!(
        playback.measures["longest_replay_bars"].mean > 2.0,
        "playback: {:?}",
        playback.measures["longest_replay_bars"]
    );
    assert!(
        point("cap2").measures["longest_take_run_bars"].hi <= 2.0 + 1e-9,
        "{:?}",
        point("cap2").measures["longest_take_run_bars"]
    );

    // Played back on this music (slower than the salsa: every warp above 1), the same segments
    // move less, and Div_k on the music falls below Div_k at their own tempo. (A take at its
    // own tempo moving as the take does is checked below.)
    for d in result.dances.iter().filter(|d| d.point == PLAYBACK) {
        assert!(d.warp_min > 1.0, "{} is not slower than the salsa (warp {:.2})", d.track, d.warp_min);
    }
    let (on_music, own) = (playback.measures["div_k"].mean, playback.measures["div_k_own_tempo"].mean);
    eprintln!(
        "playback: Div_k {on_music:.2} on the music, {own:.2} at its own tempo; the database {:.2}",
        result.database.div_k
    );
    assert!(
        own > on_music,
        "playback: Div_k {on_music:.2} on the music, {own:.2} at its own tempo, the database {:.2}",
        result.database.div_k
    );

    // The per-track table: a row per track, a column per point.
    let md = result.per_track_markdown();
    for t in &result.tracks {
        let row =
            md.lines().find(|l| l.starts_with(&format!("| {t} |"))).unwrap_or_else(|| panic!("no row for {t}:\n{md}"));
        assert_eq!(row.matches(" / ").count(), result.points.len(), "{row}");
    }
    assert!(result.markdown().contains("| playback |"));
}

/// Each segment at its own count times: warp 1, one after another.
#[test]
fn own_tempo_placements_keep_every_segment_at_its_own_timing() {
    let tmp = tempfile::tempdir().unwrap();
    let db = common::build_db(&common::sample_motion(), None, tmp.path(), false);
    let segments: Vec<usize> = vec![3, 0, 7, 7 + 1, 2];
    let placed = synthesis::own_tempo_placements(&db, &segments, 1.5);
    assert_eq!(placed.len(), segments.len());
    let mut t = 1.5;
    for (p, &s) in placed.iter().zip(&segments) {
        let own = &db.segments[s].beats_s;
        assert_eq!(p.segment, s);
        assert!((p.bar_beats_s[0] - t).abs() < 1e-12, "not contiguous");
        for (a, b) in p.bar_beats_s.windows(2).zip(own.windows(2)) {
            assert!(((a[1] - a[0]) - (b[1] - b[0])).abs() < 1e-9, "segment {s}: a count's length changed");
        }
        t = *p.bar_beats_s.last().unwrap();
    }
}

/// A take's segments in order at their own tempo move as the take does: the mean kinetic
/// features of the dance's clips are those of the take's (within 10 %), and the same segments
/// played 1.5 times slower are not.
#[test]
fn a_take_played_back_at_its_own_tempo_moves_as_the_take_does() {
    use choreo::metrics::{MetricsSettings, clip_features, evaluate, geometric::BodyScale};
    let tmp = tempfile::tempdir().unwrap();
    let db = common::build_db(&common::sample_motion(), None, tmp.path(), false);
    let metrics = MetricsSettings::default();
    let map = evaluate::joint_map(&db, &metrics);
    let mean_kinetic = |body: &choreo::metrics::Body| -> Vec<f64> {
        let (kin, _) = clip_features(body, &BodyScale::of(body), metrics.clip_s, metrics.upstream_quirks);
        assert!(!kin.is_empty());
        (0..kin[0].len()).map(|j| kin.iter().map(|c| c[j] as f64).sum::<f64>() / kin.len() as f64).collect()
    };
    let gap = |a: &[f64], b: &[f64]| -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt() / b.iter().map(|y| y * y).sum::<f64>().sqrt()
    };
    for take in 0..2 {
        let segments: Vec<usize> = (0..db.segments.len()).filter(|&s| db.segments[s].take.index() == take).collect();
        assert!(segments.len() >= 4, "take {take} has {} segments", segments.len());
        let reference = mean_kinetic(&evaluate::take_body(&db, &db.takes[take], map).unwrap());
        let own = synthesis::own_tempo_placements(&db, &segments, 0.0);
        let dance = |placements: &[synthesis::assemble::Placement]| {
            mean_kinetic(
                &evaluate::dance_body(&synthesis::assemble::assemble(&db, placements, 60.0, 0.2).unwrap(), map)
                    .unwrap(),
            )
        };
        let at_own = gap(&dance(&own), &reference);
        let slower: Vec<synthesis::assemble::Placement> = own
            .iter()
            .map(|p| synthesis::assemble::Placement {
                segment: p.segment,
                bar_beats_s: p.bar_beats_s.iter().map(|t| 1.5 * t).collect(),
                mirrored: false,
            })
            .collect();
        let at_slower = gap(&dance(&slower), &reference);
        eprintln!(
            "take {take}: kinetic features {at_own:.3} from the take's at its own tempo, {at_slower:.3} 1.5 times slower"
        );
        assert!(at_own < 0.1, "take {take}: {at_own:.3} from the take's own features");
        assert!(at_slower > 0.3, "take {take}: 1.5 times slower only {at_slower:.3} from the take's");
    }
}

/// `music_band`: every free bar takes a segment whose intensity percentile lies within the
/// band's share of the bar's loudness percentile, and the dance's intensity follows the music
/// more closely than without the band.
#[test]
fn the_music_band_keeps_each_free_bar_near_its_loudness() {
    let tmp = tempfile::tempdir().unwrap();
    let db = common::build_db(&common::sample_motion(), None, tmp.path(), false);
    let music = choreo::music::analyze_file(&common::vibe_ace(), &Default::default()).unwrap();
    let loudness = choreo::features::percentiles(&music.bars.iter().map(|b| b.rms_mean).collect::<Vec<_>>());
    let fixed = choreo::synthesis::fixed_bars([(3, 5)]);
    let fit = |settings: &SynthesisSettings| -> (f64, f64) {
        let plan = synthesis::plan(&db, &music, &fixed, settings).unwrap();
        let gaps: Vec<f64> = plan
            .bars
            .iter()
            .filter(|b| !b.fixed)
            .map(|b| (db.features().intensity_percentile[b.segment] - loudness[b.bar]).abs())
            .collect();
        (gaps.iter().sum::<f64>() / gaps.len() as f64, gaps.iter().copied().fold(0.0, f64::max))
    };
    let share = 0.25;
    // Over every segment of the sample (both roles), whose percentiles the band reads: the
    // nearest quarter of them lies within a quarter of the range.
    let any = choreo::synthesis::role::RoleSetting::Any;
    let (banded_mean, banded_max) = fit(&SynthesisSettings { music_band: share, role: any, ..Default::default() });
    let (plain_mean, _) = fit(&SynthesisSettings { role: any, ..Default::default() });
    // The nearest quarter of the segments lies within a quarter of the percentile range (one
    // segment's step of slack for ties at the band's edge).
    let step = 1.0 / (db.segments.len() - 1) as f64;
    assert!(banded_max <= share + step + 1e-9, "a free bar's segment lies {banded_max:.3} from its loudness");
    assert!(banded_mean < 0.5 * plain_mean, "band: mean gap {banded_mean:.3}, without: {plain_mean:.3}");
    // The fixed bar stays.
    let plan =
        synthesis::plan(&db, &music, &fixed, &SynthesisSettings { music_band: share, ..Default::default() }).unwrap();
    assert_eq!(plan.bars[3].segment, 5);
    assert!(SynthesisSettings { music_band: 0.0, ..Default::default() }.validate().is_err());
    assert!(SynthesisSettings { music_band: 1.5, ..Default::default() }.validate().is_err());
}
