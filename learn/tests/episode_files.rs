//! Episode files as a user meets them: what is written reads back exactly; a corrupt,
//! truncated, foreign or unfinished file is an error naming the file, never a panic
//! (a seeded mutation test corrupts a real episode hundreds of ways); a dataset repairs
//! itself on open and says what it did.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use vril_learn::dataset::Dataset;
use vril_learn::episode::{
    EpisodeHeader, EpisodeOutcome, EpisodeWriter, FORMAT_VERSION, TickRecord, parse_episode,
    read_episode,
};
use vril_sim::observation::{CameraFrame, Observation};
use vril_sim::{Control, GovernorStats};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vril-learn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn header(seed: u64) -> EpisodeHeader {
    EpisodeHeader {
        format_version: FORMAT_VERSION,
        task: "reaching".into(),
        split: "train".into(),
        seed,
        operator: "scripted".into(),
        initial_state: vec![("bottle".into(), [0.5, -0.1, 0.75, 0.0, 0.0, 0.0, 1.0])],
        camera_width: 160,
        camera_height: 120,
        noise: None,
        hd_camera: None,
        vril_version: "test".into(),
        config: serde_json::json!({"a": 1}),
    }
}

/// A synthetic observation whose every pixel and number depends on the tick.
fn observation(tick: u32) -> Observation {
    let n = 160 * 120;
    let rgb: Vec<u8> = (0..3 * n)
        .map(|i| ((i as u32 * 7 + tick) % 251) as u8)
        .collect();
    let depth: Vec<f32> = (0..n)
        .map(|i| 0.5 + (i % 97) as f32 * 0.01 + tick as f32 * 1e-3)
        .collect();
    let history: Vec<f64> = (0..45)
        .map(|i| f64::from(i) * 0.01 + f64::from(tick))
        .collect();
    Observation::new(
        tick,
        CameraFrame::new(160, 120, rgb, depth).unwrap(),
        &history,
        tick.is_multiple_of(3),
    )
    .unwrap()
}

fn write_episode(dir: &Path, name: &str, ticks: u32) -> PathBuf {
    let mut w = EpisodeWriter::create(dir, name, &header(7)).unwrap();
    for t in 0..ticks {
        let o = observation(t);
        w.write_tick(&TickRecord {
            observation: &o,
            control: Control {
                omega: Vector3::new(0.1, -0.2, f64::from(t)),
                v: Vector3::new(0.01, 0.02, 0.03),
                g: f64::from(t % 2),
            },
            base_from_target: Isometry3::translation(0.5, 0.0, f64::from(t)),
            frames: vec![("base", "right_tool", Isometry3::identity())],
            intrinsics: [147.0, 147.0, 80.0, 60.0],
            left_gripper_points: Vec::new(),
            governor: GovernorStats::default(),
            source: "scripted",
        })
        .unwrap();
    }
    let outcome = EpisodeOutcome {
        success: true,
        detail: "test".into(),
        failures: vec![],
        length_ticks: ticks,
    };
    w.finish(&outcome, &[1.0; 9], None).unwrap()
}

#[test]
fn what_is_written_reads_back_exactly_and_the_partial_is_gone() {
    let dir = temp_dir("roundtrip");
    let path = write_episode(&dir, "ep", 12);
    assert_eq!(path, dir.join("ep.mcap"));
    assert!(!dir.join("ep.mcap.partial").exists());
    let e = read_episode(&path).unwrap();
    assert_eq!(e.header, header(7));
    assert_eq!(e.outcome.length_ticks, 12);
    assert_eq!(e.samples.len(), 12);
    assert_eq!(e.final_gripper_points, vec![1.0; 9]);
    for (t, s) in e.samples.iter().enumerate() {
        assert!(
            s.observation == observation(t as u32),
            "tick {t}'s observation differs"
        );
        assert_eq!(s.control.omega.z, t as f64);
        assert_eq!(s.control.g, (t % 2) as f64);
        assert_eq!(
            s.gripper_points,
            observation(t as u32).gripper_points().to_vec()
        );
    }
}

#[test]
fn broken_files_are_errors_that_name_the_file() {
    let dir = temp_dir("broken");
    let path = write_episode(&dir, "ep", 6);
    let bytes = std::fs::read(&path).unwrap();
    let named = |r: Result<vril_learn::episode::EpisodeFile, vril_learn::LearnError>| {
        let msg = r.expect_err("a broken file read as an episode").to_string();
        assert!(msg.contains("ep.mcap") || msg.contains("x.mcap"), "{msg}");
        msg
    };
    // Truncated anywhere.
    for cut in [0, 7, 100, bytes.len() / 3, bytes.len() / 2, bytes.len() - 9] {
        named(parse_episode(&path, &bytes[..cut]));
    }
    // Foreign: random bytes, and a valid MCAP that is not a vril episode.
    named(parse_episode(&path, b"\x89MCAP0\r\nnot really"));
    let foreign = dir.join("x.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        w.finish().unwrap();
    }
    let msg = named(read_episode(&foreign));
    assert!(msg.contains("not a vril episode"), "{msg}");
    // Missing: a file that is not there.
    let msg = read_episode(&dir.join("nope.mcap"))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("nope.mcap"), "{msg}");
}

#[test]
fn a_seeded_mutation_fuzz_of_a_real_episode_never_panics() {
    let dir = temp_dir("fuzz");
    let path = write_episode(&dir, "ep", 4);
    let bytes = std::fs::read(&path).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(2026);
    let (mut ok, mut errors) = (0, 0);
    for _ in 0..400 {
        let mut m = bytes.clone();
        match rng.random_range(0..4) {
            0 => {
                // Flip a few bytes.
                for _ in 0..rng.random_range(1..8) {
                    let i = rng.random_range(0..m.len());
                    m[i] ^= 1 << rng.random_range(0..8);
                }
            }
            1 => {
                // Truncate.
                m.truncate(rng.random_range(0..m.len()));
            }
            2 => {
                // Overwrite a run with random bytes.
                let i = rng.random_range(0..m.len());
                let n = rng.random_range(1..64).min(m.len() - i);
                for b in &mut m[i..i + n] {
                    *b = rng.random();
                }
            }
            _ => {
                // Duplicate a slice into the middle.
                let i = rng.random_range(0..m.len());
                let j = rng.random_range(i..m.len());
                let piece = m[i..j].to_vec();
                let at = rng.random_range(0..m.len());
                m.splice(at..at, piece);
            }
        }
        match std::panic::catch_unwind(|| parse_episode(&path, &m)) {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(e.to_string().contains("ep.mcap"), "{e}");
                errors += 1;
            }
            Err(_) => panic!("the reader panicked on a corrupted file"),
        }
    }
    assert!(
        errors > 300,
        "{errors} of 400 mutations detected ({ok} read)"
    );
}

#[test]
fn a_dataset_moves_partials_aside_adds_strays_and_drops_missing_entries() {
    let dir = temp_dir("dataset");
    let (mut d, report) = Dataset::open(&dir, "reaching").unwrap();
    assert!(report.is_clean());
    let work = d.work_dir();
    let a = write_episode(&work, "a", 5);
    let a = d.add(&a).unwrap();
    let b = write_episode(&work, "b", 7);
    d.add(&b).unwrap();
    assert_eq!(d.manifest().episodes.len(), 2);
    assert!((d.manifest().mean_length_ticks - 6.0).abs() < 1e-9);
    // A crash: a partial in the work directory and one in the dataset, a finished file
    // the manifest never heard of, and an entry whose file is gone.
    std::fs::write(work.join("c.mcap.partial"), b"half").unwrap();
    std::fs::write(dir.join("d.mcap.partial"), b"half").unwrap();
    write_episode(&dir, "e", 3);
    std::fs::remove_file(&a).unwrap();
    let (d, report) = Dataset::open(&dir, "reaching").unwrap();
    assert_eq!(
        report.moved_partials,
        vec!["d.mcap.partial".to_owned(), "c.mcap.partial".to_owned()]
    );
    assert_eq!(report.added, vec!["e.mcap".to_owned()]);
    assert_eq!(report.dropped, vec!["a.mcap".to_owned()]);
    assert!(dir.join("partial/c.mcap.partial").exists());
    let files: Vec<_> = d
        .manifest()
        .episodes
        .iter()
        .map(|e| e.file.clone())
        .collect();
    assert_eq!(files, vec!["b.mcap".to_owned(), "e.mcap".to_owned()]);
    // Opened again, it is consistent.
    let (_, again) = Dataset::open(&dir, "reaching").unwrap();
    assert!(again.is_clean(), "{again:?}");
    // Another task's dataset is refused.
    assert!(Dataset::open(&dir, "cloth").is_err());
}
