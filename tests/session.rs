//! The authoring session (`choreo::session`) on the bundled data, driven through its one
//! `step`: the paper's Fig. 1 editing loop (fixed bars never move), undo and redo, and a
//! session resumed from its log exactly as it stood.

mod common;

use choreo::ids::{BarIndex, SegmentId};
use choreo::session::log::{LogWriter, Verdict};
use choreo::session::{Action, Authoring, Song, StepError};

fn song() -> &'static Song {
    let db = choreo::features::read_database(&common::server::sample_db_file()).unwrap();
    Box::leak(Box::new(
        Song::standalone(db, common::analysis(&common::vibe_ace()), Default::default(), Default::default()).unwrap(),
    ))
}

fn begin(song: &'static Song, dir: &std::path::Path) -> (Authoring, LogWriter, std::path::PathBuf) {
    let path = dir.join("s0123456789abcdef.jsonl");
    let mut log = LogWriter::create(&path).unwrap();
    let auth = Authoring::begin(song, "s0123456789abcdef", "vibe-ace", &mut log).unwrap();
    (auth, log, path)
}

/// Allowed segments, the first few (the dance may use them).
fn allowed(song: &Song, n: usize) -> Vec<SegmentId> {
    song.library.allowed.iter().enumerate().filter(|(_, a)| **a).map(|(i, _)| SegmentId(i)).take(n).collect()
}

/// Everything a session is, for comparing two.
fn state(a: &Authoring) -> impl PartialEq + std::fmt::Debug + use<> {
    let bars: Vec<_> = a.bars.iter().map(|(b, s)| (*b, s.closed.clone(), s.open.clone(), s.verdicts.clone())).collect();
    (bars, a.fixed.clone(), a.mirrored.clone(), a.shortlist.clone(), a.plan.clone(), a.can_undo())
}

/// [`state`] and what redo could take again: what a resumed session must also be.
fn whole(a: &Authoring) -> impl PartialEq + std::fmt::Debug + use<> {
    (state(a), a.can_redo())
}

#[test]
fn the_editing_loop_keeps_fixed_bars() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, _) = begin(song, tmp.path());
    let seg = allowed(song, 40);
    let (four, nine) = (BarIndex(4), BarIndex(9));
    s.step(&mut log, Action::Fix { bar: four, segment: seg[10] }).unwrap();
    assert_eq!(s.plan.bars[4].segment, seg[10].index());
    // Keep what synthesis put on bar 9, change bar 4: bar 9 stays, bar 4 changes.
    let kept = SegmentId(s.plan.bars[9].segment);
    s.step(&mut log, Action::Fix { bar: nine, segment: kept }).unwrap();
    s.step(&mut log, Action::Fix { bar: four, segment: seg[20] }).unwrap();
    assert_eq!(s.plan.bars[4].segment, seg[20].index());
    assert_eq!(s.plan.bars[9].segment, kept.index());
    assert!(s.plan.bars[4].fixed && s.plan.bars[9].fixed);
    s.step(&mut log, Action::Free { bar: four }).unwrap();
    assert!(!s.fixed.contains_key(&four) && !s.plan.bars[4].fixed);
    assert_eq!(s.plan.bars[9].segment, kept.index(), "a fixed bar never moves");
    // Bad ids are refused by name and change nothing.
    let before = state(&s);
    let e = s.step(&mut log, Action::Fix { bar: BarIndex(10_000), segment: seg[1] }).unwrap_err();
    assert!(matches!(e, StepError::NoSuchBar { .. }) && e.is_request_error(), "{e}");
    let e = s.step(&mut log, Action::Fix { bar: four, segment: SegmentId(1_000_000) }).unwrap_err();
    assert!(matches!(e, StepError::NoSuchSegment { .. }), "{e}");
    assert!(matches!(s.step(&mut log, Action::Free { bar: four }), Err(StepError::NotFixed { .. })));
    assert!(matches!(s.step(&mut log, Action::More { bar: four }), Err(StepError::NotOpen { .. })));
    assert!(state(&s) == before);
}

#[test]
fn undo_and_redo_walk_the_steps_back_and_forth() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, _) = begin(song, tmp.path());
    let bar = BarIndex(3);
    s.step(&mut log, Action::Open { bar }).unwrap();
    let c: Vec<SegmentId> = s.bars[&bar].open.candidates.iter().map(|&c| SegmentId(c)).collect();
    let mut states = vec![state(&s)];
    for action in [
        Action::Judge { bar, segment: c[0], verdict: Verdict::Like },
        Action::Judge { bar, segment: c[1], verdict: Verdict::Reject },
        Action::More { bar },
        Action::Fix { bar, segment: c[0] },
    ] {
        s.step(&mut log, action).unwrap();
        states.push(state(&s));
    }
    assert!(!s.can_redo());
    for k in (0..4).rev() {
        s.step(&mut log, Action::Undo).unwrap();
        assert!(state(&s) == states[k], "undo {k}");
        assert!(s.can_redo());
    }
    assert!(matches!(s.step(&mut log, Action::Undo), Err(StepError::NothingToUndo)));
    for k in 1..=4 {
        s.step(&mut log, Action::Redo).unwrap();
        assert!(state(&s) == states[k], "redo {k}");
    }
    assert!(matches!(s.step(&mut log, Action::Redo), Err(StepError::NothingToRedo)));
    // A new step after an undo forgets what redo could take again.
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Free { bar: BarIndex(0) }).unwrap_err();
    s.step(
        &mut log,
        Action::Judge { bar, segment: SegmentId(s.bars[&bar].open.candidates[2]), verdict: Verdict::Like },
    )
    .unwrap();
    assert!(!s.can_redo());
}

#[test]
fn a_session_resumed_from_its_log_is_what_it_was() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, path) = begin(song, tmp.path());
    let (a, b) = (BarIndex(2), BarIndex(7));
    s.step(&mut log, Action::Open { bar: a }).unwrap();
    let c: Vec<SegmentId> = s.bars[&a].open.candidates.iter().map(|&c| SegmentId(c)).collect();
    s.step(&mut log, Action::Judge { bar: a, segment: c[2], verdict: Verdict::Like }).unwrap();
    s.step(&mut log, Action::Judge { bar: a, segment: c[4], verdict: Verdict::Reject }).unwrap();
    s.step(&mut log, Action::More { bar: a }).unwrap();
    s.step(
        &mut log,
        Action::Judge { bar: a, segment: SegmentId(s.bars[&a].open.candidates[1]), verdict: Verdict::Like },
    )
    .unwrap();
    s.step(&mut log, Action::Fix { bar: a, segment: c[2] }).unwrap();
    s.step(&mut log, Action::Open { bar: b }).unwrap();
    let d = SegmentId(s.bars[&b].open.candidates[0]);
    s.step(&mut log, Action::Fix { bar: b, segment: d }).unwrap();
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Redo).unwrap();
    let was = (state(&s), s.can_redo());
    drop(log);

    let (mut r, mut log) = Authoring::resume(song, &path).unwrap_or_else(|e| panic!("{e}"));
    assert!((state(&r), r.can_redo()) == was, "the resumed session is the session as it stood, redo included");
    // It goes on in the same log, seqs running on; the next redo is the same on both.
    r.step(&mut log, Action::Redo).unwrap();
    let read = choreo::session::log::read_log(&path).unwrap();
    assert!(read.lines.iter().enumerate().all(|(i, l)| l.seq == i as u64), "seqs run on without gaps");
    assert_eq!(r.fixed.get(&b), Some(&d));
    // And a resume of that log is the same again.
    drop(log);
    let (again, _) = Authoring::resume(song, &path).unwrap();
    assert!(state(&again) == state(&r));
}

#[test]
fn a_log_of_another_song_or_a_torn_log_is_handled() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, path) = begin(song, tmp.path());
    s.step(&mut log, Action::Fix { bar: BarIndex(1), segment: allowed(song, 3)[2] }).unwrap();
    drop(log);
    // Another song's hash: refused, naming the log and the reason.
    let text = std::fs::read_to_string(&path).unwrap();
    let other = tmp.path().join("other.jsonl");
    std::fs::write(&other, text.replacen(&song.music.content_hash, "0000", 1)).unwrap();
    let e = Authoring::resume(song, &other).err().expect("another song is refused").to_string();
    assert!(e.contains("another song") && e.contains("other.jsonl"), "{e}");
    // A torn last line (a server killed mid-write) is dropped; the session goes on after it.
    let torn = tmp.path().join("torn.jsonl");
    std::fs::write(&torn, format!("{text}{{\"seq\": 99, \"t_ms\"")).unwrap();
    let (r, mut log) = Authoring::resume(song, &torn).unwrap();
    assert_eq!(r.fixed.len(), 1);
    let mut r = r;
    r.step(&mut log, Action::Free { bar: BarIndex(1) }).unwrap();
    let read = choreo::session::log::read_log(&torn).unwrap();
    assert!(read.lines.iter().enumerate().all(|(i, l)| l.seq == i as u64));
}

/// Regression (issue 32.3): `choreo report --sessions` merged logs made on other databases and
/// songs. A log records its database's key and its song's content hash; the report skips (and
/// lists) a log of another one, and `--resume` refuses it by name.
#[test]
fn logs_of_another_database_or_song_are_skipped_by_the_report_and_refused_by_resume() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, good) = begin(song, tmp.path());
    s.step(&mut log, Action::Open { bar: BarIndex(4) }).unwrap();
    drop(log);
    let text = std::fs::read_to_string(&good).unwrap();
    let (first, rest) = text.split_once('\n').unwrap();
    let start: serde_json::Value = serde_json::from_str(first).unwrap();
    let forged = |field: &str, name: &str| {
        let mut st = start.clone();
        st[field] = serde_json::json!("0000000000000000000000000000000000000000000000000000000000000000");
        let p = tmp.path().join(name);
        std::fs::write(&p, format!("{st}\n{rest}")).unwrap();
        p
    };
    let other_db = forged("db_key", "other-db.jsonl");
    let other_song = forged("music_hash", "other-song.jsonl");
    // An experiment folder made on this database and song.
    let dir = tmp.path().join("experiment");
    std::fs::create_dir_all(&dir).unwrap();
    let manifest = serde_json::json!({
        "database": {"key": song.library.db.key},
        "music": [{"content_hash": song.music.content_hash}],
    });
    std::fs::write(dir.join("manifest.json"), manifest.to_string()).unwrap();
    let made_on = choreo::report::sessions::MadeOn::of_folder(&dir).unwrap();
    let r =
        choreo::report::sessions::write(&dir, &[good.clone(), other_db.clone(), other_song.clone()], &made_on).unwrap();
    assert_eq!(r.sessions, 1, "only the log of this database and song is merged");
    assert_eq!(r.skipped.len(), 2, "{:?}", r.skipped);
    assert!(r.skipped[0].0 == other_db && r.skipped[0].1.contains("another database"), "{:?}", r.skipped);
    assert!(r.skipped[1].0 == other_song && r.skipped[1].1.contains("song"), "{:?}", r.skipped);
    assert!(r.markdown.contains("other-db.jsonl") && r.markdown.contains("other-song.jsonl"), "{}", r.markdown);
    for (p, says) in [(&other_db, "another database"), (&other_song, "song")] {
        let e = Authoring::resume(song, p).err().expect("a log of another database or song is refused").to_string();
        assert!(e.contains(p.file_name().unwrap().to_str().unwrap()) && e.contains(says), "{e}");
    }
}

/// A shortlist survives rounds, undo takes a star back, a repeat fixes the target bars with the
/// source bars' segments as one step (one undo takes it all back), and a session resumed from
/// its log has the same shortlist and repeats.
#[test]
fn shortlists_and_repeats_are_steps_of_the_session() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, path) = begin(song, tmp.path());
    let four = BarIndex(4);
    s.step(&mut log, Action::Open { bar: four }).unwrap();
    let c = s.bars[&four].open.candidates.clone();
    s.step(&mut log, Action::Shortlist { bar: four, segment: SegmentId(c[1]), keep: true }).unwrap();
    s.step(&mut log, Action::More { bar: four }).unwrap();
    assert_eq!(s.shortlist[&four], vec![SegmentId(c[1])], "kept across rounds");
    let e = s.step(&mut log, Action::Shortlist { bar: four, segment: SegmentId(c[1]), keep: true }).unwrap_err();
    assert!(matches!(e, StepError::Shortlisted { .. }), "{e}");
    s.step(&mut log, Action::Shortlist { bar: four, segment: SegmentId(c[3]), keep: true }).unwrap();
    s.step(&mut log, Action::Undo).unwrap();
    assert_eq!(s.shortlist[&four], vec![SegmentId(c[1])], "undo takes the last star back");
    // Fix from the shortlist (a segment no longer among the open round's candidates).
    s.step(&mut log, Action::Fix { bar: four, segment: SegmentId(c[1]) }).unwrap();
    assert_eq!(s.plan.bars[4].segment, c[1]);

    // Bars 4-7 danced again at 12-15: the sources' segments, fixed, as one step.
    let sources: Vec<usize> = (4..8).map(|k| s.plan.bars[k].segment).collect();
    let before = s.fixed.clone();
    s.step(&mut log, Action::Repeat { from: four, to: BarIndex(12), bars: 4 }).unwrap();
    assert_eq!((12..16).map(|k| s.plan.bars[k].segment).collect::<Vec<_>>(), sources);
    assert!((12..16).all(|k| s.plan.bars[k].fixed));
    assert_eq!(s.plan.bars[4].segment, c[1], "the source stays");
    let e = s.step(&mut log, Action::Repeat { from: four, to: BarIndex(s.plan.bars.len() - 2), bars: 4 }).unwrap_err();
    assert!(matches!(e, StepError::BadRepeat { .. }), "{e}");
    s.step(&mut log, Action::Undo).unwrap();
    assert_eq!(s.fixed, before, "one undo takes the whole repeat back");
    s.step(&mut log, Action::Redo).unwrap();
    assert_eq!((12..16).map(|k| s.plan.bars[k].segment).collect::<Vec<_>>(), sources);

    // Resumed from its log: the same session.
    let want = whole(&s);
    drop(log);
    let (back, _) = Authoring::resume(song, &path).unwrap();
    assert!(whole(&back) == want, "the resumed session is the one that was left");
    let read = choreo::session::log::read_log(&path).unwrap();
    assert_eq!(read.start.format, choreo::session::log::LOG_FORMAT);
    let fixed = read.fixed_bars();
    assert_eq!((12..16).map(|k| fixed[&BarIndex(k)].0.index()).collect::<Vec<_>>(), sources);
}

#[test]
fn a_mirrored_bar_is_a_step_repeated_undone_and_resumed() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, path) = begin(song, tmp.path());
    let (three, nine) = (BarIndex(3), BarIndex(9));
    let plain = s.plan.clone();
    let poses = s.poses.clone();
    s.step(&mut log, Action::Mirror { bar: three }).unwrap();
    assert!(s.mirrored.contains(&three) && s.plan.bars[3].mirrored && s.plan.bars[3].fixed);
    assert_eq!(s.plan.bars[3].segment, plain.bars[3].segment, "the bar keeps its segment, mirrored");
    assert!(s.poses[0].positions != poses[0].positions, "the dance changed");
    // The junctions around the mirrored bar are scored from the mirrored motion.
    assert_ne!(s.plan.bars[3].s_seg, plain.bars[3].s_seg);
    // Copied with the phrase: bars 2-4 again at 8-10, the mirror with them.
    s.step(&mut log, Action::Repeat { from: BarIndex(2), to: BarIndex(8), bars: 3 }).unwrap();
    assert!(s.plan.bars[9].mirrored && !s.plan.bars[8].mirrored && !s.plan.bars[10].mirrored);
    assert_eq!(s.plan.bars[9].segment, s.plan.bars[3].segment);
    // Mirrored again: the mirror is off, the bar stays fixed.
    s.step(&mut log, Action::Mirror { bar: nine }).unwrap();
    assert!(!s.plan.bars[9].mirrored && s.plan.bars[9].fixed);
    s.step(&mut log, Action::Undo).unwrap();
    assert!(s.plan.bars[9].mirrored, "undo puts the mirror back");
    // A fix puts a plain segment on; freeing a mirrored bar drops its mirror.
    let other = allowed(song, 3).into_iter().find(|&g| g.index() != s.plan.bars[3].segment).unwrap();
    s.step(&mut log, Action::Fix { bar: three, segment: other }).unwrap();
    assert!(!s.mirrored.contains(&three));
    s.step(&mut log, Action::Undo).unwrap();
    assert!(s.mirrored.contains(&three));
    s.step(&mut log, Action::Free { bar: nine }).unwrap();
    assert!(!s.mirrored.contains(&nine) && !s.plan.bars[9].fixed);
    s.step(&mut log, Action::Undo).unwrap();
    let e = s.step(&mut log, Action::Mirror { bar: BarIndex(s.plan.bars.len()) }).unwrap_err();
    assert!(matches!(e, StepError::NoSuchBar { .. }), "{e}");

    let want = whole(&s);
    drop(log);
    let (back, _) = Authoring::resume(song, &path).unwrap();
    assert!(whole(&back) == want, "the resumed session is the one that was left");
    assert_eq!(back.mirrored, [three, nine].into_iter().collect());
    let read = choreo::session::log::read_log(&path).unwrap();
    let fixed = read.fixed_bars();
    assert_eq!(fixed[&nine].0.index(), s.plan.bars[3].segment);
}

/// A new step that is the same as the last one undone (a mirror pressed again) is a new step,
/// not its redo: it forgets what redo could take again, and so does the session resumed from
/// its log (the log says which steps are redos).
#[test]
fn a_new_step_equal_to_an_undone_one_is_not_its_redo_after_a_resume() {
    let song = song();
    let tmp = tempfile::tempdir().unwrap();
    let (mut s, mut log, path) = begin(song, tmp.path());
    let (three, five) = (BarIndex(3), BarIndex(5));
    s.step(&mut log, Action::Mirror { bar: three }).unwrap();
    s.step(&mut log, Action::Mirror { bar: five }).unwrap();
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Mirror { bar: three }).unwrap();
    assert!(!s.can_redo(), "a new step forgets the redos");
    // And a real redo, after another undo, is one.
    s.step(&mut log, Action::Undo).unwrap();
    s.step(&mut log, Action::Redo).unwrap();
    assert!(s.mirrored.contains(&three) && !s.can_redo());
    let want = whole(&s);
    drop(log);
    let (back, _) = Authoring::resume(song, &path).unwrap();
    assert!(whole(&back) == want, "the resumed session is the one that was left");
}

/// The rounds a simulated user sees on `bar` of `song` under the search, as the experiment runs
/// it (seed 0, the song's allowed segments and the bar's music percentile).
fn simulated_on(
    song: &Song,
    settings: &choreo::search::SearchSettings,
    user: &choreo::search::UserSpec,
    bar: BarIndex,
) -> Vec<choreo::search::Round> {
    use choreo::session::simulate::{SessionInputs, run_arm};
    let inputs = SessionInputs {
        settings,
        music_percentile: song.percentile[bar.index()],
        user,
        seed: 0,
        allowed: Some(&song.library.allowed),
        arm: choreo::search::Arm::Search,
        taste: None,
        part: None,
        music_hash: None,
        taste_seed: None,
    };
    run_arm(&song.library.db, &inputs).unwrap().rounds
}

/// A simulated user and a person on the page step the same bar search
/// (`choreo::session::bar::BarSearch`): a scripted user's verdicts, given on the page's session
/// one click at a time, show the same rounds, under Rocchio and under the learned feedback.
#[test]
fn a_simulated_user_and_a_person_with_the_same_verdicts_see_the_same_rounds() {
    use choreo::search::{FeedbackKind, SearchSettings, UserSpec};
    let db = || choreo::features::read_database(&common::server::sample_db_file()).unwrap();
    // Likes and rejections by position among the round's candidates, in the round's order.
    let script = [(vec![0, 3], vec![1]), (vec![2], vec![0, 5]), (vec![], vec![4]), (vec![1, 4], vec![])];
    let rounds_json: Vec<serde_json::Value> =
        script.iter().map(|(l, r)| serde_json::json!({ "like": l, "reject": r })).collect();
    let user: UserSpec =
        serde_json::from_value(serde_json::json!({ "name": "script", "kind": "scripted", "rounds": rounds_json }))
            .unwrap();
    for feedback in [FeedbackKind::Rocchio, FeedbackKind::Learned] {
        let settings = SearchSettings { feedback, rounds: script.len(), ..Default::default() };
        let song: &'static Song = Box::leak(Box::new(
            Song::standalone(db(), common::analysis(&common::vibe_ace()), settings.clone(), Default::default())
                .unwrap(),
        ));
        let bar = BarIndex(3);
        let simulated = simulated_on(song, &settings, &user, bar);
        assert_eq!(simulated.len(), script.len());
        let tmp = tempfile::tempdir().unwrap();
        let (mut page, mut log, _) = begin(song, tmp.path());
        page.step(&mut log, Action::Open { bar }).unwrap();
        for (like, reject) in &script {
            let candidates = page.bars[&bar].open.candidates.clone();
            for (positions, verdict) in [(like, Verdict::Like), (reject, Verdict::Reject)] {
                for &p in positions {
                    let segment = SegmentId(candidates[p]);
                    page.step(&mut log, Action::Judge { bar, segment, verdict }).unwrap();
                }
            }
            page.step(&mut log, Action::More { bar }).unwrap();
        }
        let seen = |r: &choreo::search::Round| (r.round, r.candidates.clone(), r.liked.clone(), r.rejected.clone());
        let on_page: Vec<_> = page.bars[&bar].closed.iter().map(seen).collect();
        assert_eq!(on_page, simulated.iter().map(seen).collect::<Vec<_>>(), "{feedback:?}");
        // Every round is judged as scripted, and the rounds differ (the feedback moved them).
        assert!(simulated.iter().zip(&script).all(|(r, (l, _))| r.liked.len() == l.len()));
        assert_ne!(simulated[0].candidates, simulated[1].candidates);
    }
}

/// A bar whose every allowed segment has been shown closes no more rounds: the page's `More`
/// is refused and changes nothing, and a simulated user's session ends on that round too.
#[test]
fn a_bar_with_nothing_left_to_show_refuses_more_and_ends_the_simulated_session() {
    use choreo::search::{FeedbackKind, SearchSettings, UserSpec};
    // The learned feedback, so that what the bar has learned shows whether a refused round was
    // taken in.
    let settings = SearchSettings { rounds: 1000, feedback: FeedbackKind::Learned, ..Default::default() };
    let db = choreo::features::read_database(&common::server::sample_db_file()).unwrap();
    let song: &'static Song = Box::leak(Box::new(
        Song::standalone(db, common::analysis(&common::vibe_ace()), settings.clone(), Default::default()).unwrap(),
    ));
    let bar = BarIndex(5);
    let tmp = tempfile::tempdir().unwrap();
    let (mut page, mut log, _) = begin(song, tmp.path());
    page.step(&mut log, Action::Open { bar }).unwrap();
    let refused = loop {
        let candidates = page.bars[&bar].open.candidates.clone();
        page.step(&mut log, Action::Judge { bar, segment: SegmentId(candidates[0]), verdict: Verdict::Like }).unwrap();
        let before = (state(&page), page.bars[&bar].learned_so_far());
        match page.step(&mut log, Action::More { bar }) {
            Ok(_) => assert!(page.bars[&bar].closed.len() < 1000, "the search never ran out"),
            Err(e) => {
                assert_eq!(
                    (state(&page), page.bars[&bar].learned_so_far()),
                    before,
                    "a refused More changed the session"
                );
                break e;
            }
        }
    };
    assert!(matches!(refused, StepError::Exhausted { bar: b } if b == bar), "{refused:?}");
    let b = &page.bars[&bar];
    let mut shown: Vec<usize> = b.closed.iter().chain([&b.open]).flat_map(|r| r.candidates.iter().copied()).collect();
    let rounds = b.closed.len() + 1;
    shown.sort_unstable();
    let allowed: Vec<usize> = (0..song.library.allowed.len()).filter(|&s| song.library.allowed[s]).collect();
    assert_eq!(shown, allowed, "every allowed segment shown once");
    // A simulated user who likes the first candidate of each round sees as many rounds.
    let user: UserSpec = serde_json::from_value(serde_json::json!({
        "name": "first", "kind": "scripted", "rounds": vec![serde_json::json!({ "like": [0] }); 1000]
    }))
    .unwrap();
    let simulated = simulated_on(song, &settings, &user, bar);
    assert_eq!(simulated.len(), rounds);
    assert_eq!(simulated.last().unwrap().candidates, b.open.candidates);
}
