//! `vril reproduce` as a user runs it, sized down (two demonstrations a row, a few
//! training steps, two test episodes): every row runs the whole pipeline and leaves its
//! report, the table's JSON, Markdown and PNG are written from the rows, a second run
//! reads finished rows back instead of running them again, and `vril reproduce report`
//! joins rows run into different directories into the same table. The success figures
//! themselves come from the full runs in `results/`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::Path;

use common::{failure, vril};

const SMALL: [&str; 10] = [
    "--max-demos",
    "2",
    "--steps",
    "2",
    "--select-every",
    "2",
    "--select-episodes",
    "1",
    "--episodes",
    "2",
];

fn table1(out: &Path, task: &str) -> serde_json::Value {
    table1_with(out, task, &[])
}

fn table1_with(out: &Path, task: &str, extra: &[&str]) -> serde_json::Value {
    let o = vril()
        .args(["reproduce", "table1", "--task", task, "--json", "--out"])
        .arg(out)
        .args(SMALL)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

/// `vril reproduce report --out OUT INPUTS... [--replace NEWER]`, which must succeed.
fn report(out: &Path, inputs: &[std::path::PathBuf], replace: Option<&Path>) {
    let mut c = vril();
    c.args(["reproduce", "report", "--out"])
        .arg(out)
        .args(inputs);
    if let Some(newer) = replace {
        c.arg("--replace").arg(newer);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn table1_rows_run_resume_and_join_into_the_tables_files() {
    let a = common::temp_dir("reproduce", "a");
    let b = common::temp_dir("reproduce", "b");
    // Two machines' shares: grasping here, reaching there.
    let first = table1(&a, "grasping");
    let row = &first["grasping"];
    assert_eq!(row["episodes"], 2, "{first}");
    assert_eq!(row["demos"], 2);
    assert_eq!(row["paper_demos"], 180);
    assert_eq!(row["paper_rate"], 0.972);
    let rate = row["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    assert!(row["commit"].as_str().is_some_and(|c| !c.is_empty()));
    assert!(row["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(
        row["command"]
            .as_str()
            .unwrap()
            .contains("reproduce table1")
    );
    for f in ["table1.json", "table1.md", "table1.png"] {
        assert!(a.join(f).exists(), "no {f} in {}", a.display());
    }
    assert!(a.join("table1/grasping/model/policy.json").exists());
    assert_eq!(read_json(&a.join("table1.json")), first);
    let md = std::fs::read_to_string(a.join("table1.md")).unwrap();
    assert!(
        md.contains("| grasping | ") && md.contains("97.2 %"),
        "{md}"
    );
    assert!(md.contains("Not measured yet: reaching, pushing"), "{md}");
    // The tables' demonstrations are disturbed, and the row's line says so.
    assert_eq!(row["recipe"]["demo_disturbance_m"], 0.01);
    assert!(
        md.contains("demonstrations disturbed by 1.0 cm in free space"),
        "{md}"
    );
    let (w, h, _) = vril_render::image::read_png_rgba(&a.join("table1.png")).unwrap();
    assert!(w > 600 && h > 100, "{w}x{h}");

    // Again: the finished row is read back, not run again (its report is unchanged and
    // no stage prints progress).
    let o = vril()
        .args(["reproduce", "table1", "--task", "grasping", "--out"])
        .arg(&a)
        .args(SMALL)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("done before"), "{err}");
    assert!(!err.contains("choosing"), "{err}");
    assert_eq!(read_json(&a.join("table1.json")), first);
    // With another recipe the finished row is not passed off as its result: refused,
    // naming the row's file and both recipes.
    let err = failure(
        vril()
            .args(["reproduce", "table1", "--task", "grasping", "--out"])
            .arg(&a)
            .args(SMALL.map(|a| if a == "2" { "4" } else { a })),
    );
    assert!(
        err.contains("row.json") && err.contains("--steps 2 ") && err.contains("--steps 4 "),
        "{err}"
    );
    assert_eq!(read_json(&a.join("table1.json")), first);

    let second = table1(&b, "reaching");
    let joined = common::temp_dir("reproduce", "joined");
    let o = vril()
        .args(["reproduce", "report", "--json", "--out"])
        .arg(&joined)
        .arg(&a)
        .arg(&b)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let all = read_json(&joined.join("table1.json"));
    assert_eq!(all["grasping"], first["grasping"]);
    assert_eq!(all["reaching"], second["reaching"]);
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(printed["table1"], all);
    // Paper order in the Markdown: reaching before grasping.
    let md = std::fs::read_to_string(joined.join("table1.md")).unwrap();
    assert!(md.find("| reaching |").unwrap() < md.find("| grasping |").unwrap());

    // The same row in two directories is refused, naming both.
    let err = failure(
        vril()
            .args(["reproduce", "report", "--out"])
            .arg(&joined)
            .arg(&a)
            .arg(&a),
    );
    assert!(
        err.contains("grasping") && err.contains("remove one"),
        "{err}"
    );
    // A written table joins like a run directory: the rows of a run whose directory is
    // gone (another machine's, a lost disk's) still count, and still only once.
    let only_a = common::temp_dir("reproduce", "only-a");
    report(&only_a, std::slice::from_ref(&a), None);
    let rejoined = common::temp_dir("reproduce", "rejoined");
    report(&rejoined, &[only_a.join("table1.json"), b.clone()], None);
    assert_eq!(read_json(&rejoined.join("table1.json")), all);
    let err = failure(
        vril()
            .args(["reproduce", "report", "--out"])
            .arg(&rejoined)
            .arg(only_a.join("table1.json"))
            .arg(&a),
    );
    assert!(
        err.contains("grasping") && err.contains("remove one"),
        "{err}"
    );
    // A row measured again replaces its key's row with --replace (and only then).
    let again = common::temp_dir("reproduce", "again");
    std::fs::create_dir_all(&again).unwrap();
    let mut remeasured = all["grasping"].clone();
    remeasured["successes"] = serde_json::json!(0);
    remeasured["success_rate"] = serde_json::json!(0.0);
    std::fs::write(
        again.join("table1.json"),
        serde_json::to_vec(&serde_json::json!({ "grasping": remeasured })).unwrap(),
    )
    .unwrap();
    let err = failure(
        vril()
            .args(["reproduce", "report", "--out"])
            .arg(&rejoined)
            .arg(joined.join("table1.json"))
            .arg(again.join("table1.json")),
    );
    assert!(err.contains("--replace"), "{err}");
    report(
        &rejoined,
        &[joined.join("table1.json")],
        Some(again.join("table1.json").as_path()),
    );
    let replaced = read_json(&rejoined.join("table1.json"));
    assert_eq!(replaced["grasping"], remeasured);
    assert_eq!(replaced["reaching"], all["reaching"]);
    for d in [a, b, joined, only_a, rejoined, again] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// Another training run of a row (`--train-seed`) lives beside the first and pools with
/// it: the table's row sums their test episodes and keeps each run's own row, a written
/// table joins back to the same rows, and `--replace` replaces a key's every run.
#[test]
fn training_seeds_of_a_row_pool_into_one_row_that_keeps_each_run() {
    let out = common::temp_dir("reproduce", "seeds");
    let zero = table1(&out, "reaching");
    let both = table1_with(&out, "reaching", &["--train-seed", "1"]);
    assert!(out.join("table1/reaching/row.json").exists());
    assert!(out.join("table1/reaching-seed1/row.json").exists());
    let row = &both["reaching"];
    let runs = row["replicates"].as_array().expect("the runs it pools");
    assert_eq!(runs.len(), 2, "{row}");
    assert_eq!(
        runs[0], zero["reaching"],
        "the first run's row is kept as it was"
    );
    assert_eq!(runs[1]["recipe"]["train_seed"], 1);
    let k = |r: &serde_json::Value| r["successes"].as_u64().unwrap();
    assert_eq!(k(row), k(&runs[0]) + k(&runs[1]));
    assert_eq!(row["episodes"], 4);
    let rate = row["success_rate"].as_f64().unwrap();
    assert!((rate - k(row) as f64 / 4.0).abs() < 1e-12, "{row}");
    assert_eq!(read_json(&out.join("table1.json")), both);
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(
        md.contains(&format!(
            "| {}/4 ({}+{}) |",
            k(row),
            k(&runs[0]),
            k(&runs[1])
        )) && md.contains("reaching (training seed 1): `"),
        "{md}"
    );

    // A written table holds the runs, so it joins back to the same pooled row; the
    // same run found twice is refused.
    let joined = common::temp_dir("reproduce", "seeds-joined");
    report(&joined, &[out.join("table1.json")], None);
    assert_eq!(read_json(&joined.join("table1.json")), both);
    let err = failure(
        vril()
            .args(["reproduce", "report", "--out"])
            .arg(&joined)
            .arg(out.join("table1.json"))
            .arg(&out),
    );
    assert!(
        err.contains("reaching") && err.contains("remove one"),
        "{err}"
    );
    // --replace: the newer rows of a key take the place of every run of that key.
    let again = common::temp_dir("reproduce", "seeds-again");
    std::fs::create_dir_all(&again).unwrap();
    std::fs::write(
        again.join("table1.json"),
        serde_json::to_vec(&serde_json::json!({ "reaching": zero["reaching"] })).unwrap(),
    )
    .unwrap();
    report(
        &joined,
        &[out.join("table1.json")],
        Some(again.join("table1.json").as_path()),
    );
    assert_eq!(
        read_json(&joined.join("table1.json"))["reaching"],
        zero["reaching"]
    );
    for d in [out, joined, again] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn bad_reproduce_flags_are_errors_that_name_them() {
    let out = common::temp_dir("reproduce", "bad");
    let err = failure(
        vril()
            .args(["reproduce", "table1", "--task", "juggling", "--out"])
            .arg(&out),
    );
    assert!(err.contains("juggling"), "{err}");
    let err = failure(
        vril()
            .args(["reproduce", "table2", "--config", "huge", "--out"])
            .arg(&out),
    );
    assert!(err.contains("huge"), "{err}");
    let err = failure(
        vril()
            .args(["reproduce", "report"])
            .arg(out.join("nothing-here")),
    );
    assert!(err.contains("no row"), "{err}");
}
