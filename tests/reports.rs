//! Reports for people and Monte Carlo at scale, through the binary: `eval --report DIR`,
//! `eval --shard I/N` and `report merge`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav")).args(args).output().expect("the binary runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn succeeds(args: &[&str]) {
    let out = cavenav(args);
    assert!(out.status.success(), "{args:?} failed: {}", stderr(&out));
}

/// Runs `args`, expects failure without a panic, and returns stderr.
fn fails(args: &[&str]) -> String {
    let out = cavenav(args);
    assert!(!out.status.success(), "{args:?} should fail; stdout: {}", String::from_utf8_lossy(&out.stdout));
    let err = stderr(&out);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The small evaluation of these tests, with `extra` flags, writing JSON to `dir/name`.
fn eval(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let json = dir.join(name);
    let mut args =
        vec!["eval", "--driver", "oracle", "--suite", "test1,random", "--episodes", "6", "--envs", "2"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--json", s(&json)]);
    succeeds(&args);
    json
}

/// The three shards 0/3, 1/3, 2/3 of the small evaluation.
fn shards(dir: &Path) -> Vec<PathBuf> {
    (0..3).map(|i| eval(dir, &format!("shard-{i}.json"), &["--shard", &format!("{i}/3")])).collect()
}

/// Checks that `svg` is an SVG document whose tags nest properly.
fn assert_well_formed_svg(svg: &str, what: &str) {
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{what}: not an SVG document");
    let mut open: Vec<&str> = Vec::new();
    let mut rest = svg;
    while let Some(start) = rest.find('<') {
        let end = rest[start..].find('>').unwrap_or_else(|| panic!("{what}: unterminated tag")) + start;
        let tag = &rest[start + 1..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') || tag.ends_with('/') {
            continue;
        }
        let name = tag.trim_start_matches('/').split_whitespace().next().unwrap_or("");
        if tag.starts_with('/') {
            assert_eq!(open.pop(), Some(name), "{what}: </{name}> closes the wrong tag");
        } else {
            open.push(name);
        }
    }
    assert!(open.is_empty(), "{what}: unclosed tags {open:?}");
}

#[test]
fn merged_shards_equal_the_unsharded_report_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let whole = eval(dir.path(), "whole.json", &["--report", s(&dir.path().join("whole"))]);
    let parts = shards(dir.path());
    let first: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&parts[1]).unwrap()).unwrap();
    assert_eq!(first["shard"], serde_json::json!({"index": 1, "count": 3}));
    assert_eq!(first["suites"][0]["episodes"], 2, "shard 1/3 of 6 holds episodes 1 and 4");
    assert_eq!(first["episodes"], 6);

    let merged = dir.path().join("merged.json");
    let merged_dir = dir.path().join("merged");
    succeeds(&[
        "report",
        "merge",
        s(&parts[2]),
        s(&parts[0]),
        s(&parts[1]),
        "--out",
        s(&merged),
        "--report",
        s(&merged_dir),
    ]);
    let (merged, whole) = (std::fs::read(&merged).unwrap(), std::fs::read(&whole).unwrap());
    assert!(merged == whole, "merged shards differ from the unsharded report");
    for file in ["report.json", "report.md", "success.svg", "steps.svg"] {
        let a = std::fs::read(dir.path().join("whole").join(file)).unwrap();
        let b = std::fs::read(merged_dir.join(file)).unwrap();
        assert!(a == b, "{file} of the merged report differs from the unsharded run's");
    }
}

#[test]
fn merge_refuses_overlapping_missing_and_foreign_shards() {
    let dir = tempfile::tempdir().unwrap();
    let parts = shards(dir.path());
    let out = dir.path().join("m.json");
    let copy = dir.path().join("copy-of-0.json");
    std::fs::copy(&parts[0], &copy).unwrap();

    let err =
        fails(&["report", "merge", s(&parts[0]), s(&parts[1]), s(&copy), s(&parts[2]), "--out", s(&out)]);
    assert!(
        err.contains("copy-of-0.json") && err.contains("shard-0.json") && err.contains("overlap"),
        "{err}"
    );

    let err = fails(&["report", "merge", s(&parts[0]), s(&parts[2]), "--out", s(&out)]);
    assert!(err.contains("missing") && err.contains("shard 1"), "{err}");

    let half = eval(dir.path(), "half.json", &["--shard", "1/2"]);
    let err = fails(&["report", "merge", s(&parts[0]), s(&half), "--out", s(&out)]);
    assert!(err.contains("half.json") && err.contains("1/2") && err.contains("0/3"), "{err}");

    let junk = dir.path().join("notes.json");
    std::fs::write(&junk, "{\"hello\": 1}").unwrap();
    let err = fails(&["report", "merge", s(&parts[0]), s(&junk), "--out", s(&out)]);
    assert!(err.contains("notes.json") && err.contains("not a cavenav report"), "{err}");
    assert!(!out.exists(), "a refused merge must write nothing");
}

#[test]
fn merge_refuses_shards_of_different_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let a = eval(dir.path(), "a.json", &["--shard", "0/2", "--seed", "0"]);
    let b = eval(dir.path(), "b.json", &["--shard", "1/2", "--seed", "1"]);
    let err = fails(&["report", "merge", s(&a), s(&b), "--out", s(&dir.path().join("m.json"))]);
    assert!(err.contains("b.json") && err.contains("a.json") && err.contains("seed"), "{err}");
}

#[test]
fn impossible_shards_are_refused() {
    let base = ["eval", "--driver", "oracle", "--suite", "test1", "--episodes", "3", "--shard"];
    let err = fails(&[&base[..], &["3/3"]].concat());
    assert!(err.contains("3/3") && err.contains("0 to 2"), "{err}");
    let err = fails(&[&base[..], &["x"]].concat());
    assert!(err.contains("`x`") && err.contains("I/N"), "{err}");
    let err = fails(&[&base[..], &["1/0"]].concat());
    assert!(err.contains("at least 1"), "{err}");
}

#[test]
fn report_dir_has_table_2_and_both_plots() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report");
    let json = dir.path().join("r.json");
    succeeds(&[
        "eval",
        "--driver",
        "expert",
        "--suite",
        "test1,random",
        "--episodes",
        "6",
        "--envs",
        "2",
        "--json",
        s(&json),
        "--report",
        s(&report),
    ]);
    assert!(std::fs::read(&json).unwrap() == std::fs::read(report.join("report.json")).unwrap());
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("| Map | Accuracy | 95% CI | Average Time |"), "{md}");
    for suite in ["test1", "random"] {
        assert_eq!(md.lines().filter(|l| l.starts_with(&format!("| {suite} |"))).count(), 2, "{md}");
    }
    assert!(
        md.contains("| driver | expert |") && md.contains("| seed | 0 |") && md.contains("Crash"),
        "{md}"
    );
    for plot in ["success.svg", "steps.svg"] {
        let svg = std::fs::read_to_string(report.join(plot)).unwrap();
        assert_well_formed_svg(&svg, plot);
        assert!(svg.contains("test1") && svg.contains("random"), "{plot} lacks a suite name");
    }
}
