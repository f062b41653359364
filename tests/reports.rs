//! Reports: the shards of a run merge into the unsharded report byte for byte, merges of
//! different runs are refused naming the file, and the report folder has Table 2 and plots.

use std::path::{Path, PathBuf};

use cavenav_runs::report::{merge, EvalReport};
use cavenav_runs::{evaluate, DriverChoice, EvalSpec, Shard, Silent};

/// The small evaluation of these tests, sharded as `shard`, under `seed`.
fn run(shard: Option<Shard>, seed: u64) -> EvalReport {
    let spec = EvalSpec {
        driver: DriverChoice::Oracle,
        suites: vec!["test1".into(), "random".into()],
        episodes: 6,
        envs: 2,
        seed,
        shard,
        ..EvalSpec::default()
    };
    evaluate(&spec, &Silent).unwrap()
}

/// The small evaluation's JSON, written to `dir/name`.
fn eval(dir: &Path, name: &str, shard: Option<Shard>, seed: u64) -> PathBuf {
    let json = dir.join(name);
    run(shard, seed).write_json(&json).unwrap();
    json
}

/// The three shards 0/3, 1/3, 2/3 of the small evaluation.
fn shards(dir: &Path) -> Vec<PathBuf> {
    (0..3).map(|i| eval(dir, &format!("shard-{i}.json"), Some(Shard::new(i, 3).unwrap()), 0)).collect()
}

/// Reads the reports and merges them.
fn merged(files: &[&PathBuf]) -> Result<EvalReport, String> {
    let inputs: Vec<(PathBuf, EvalReport)> = files
        .iter()
        .map(|p| EvalReport::read_json(p).map(|r| ((*p).clone(), r)))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    merge(&inputs).map_err(|e| e.to_string())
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
    let whole = run(None, 0);
    whole.write_dir(&dir.path().join("whole")).unwrap();
    let parts = shards(dir.path());
    let first: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&parts[1]).unwrap()).unwrap();
    assert_eq!(first["shard"], serde_json::json!({"index": 1, "count": 3}));
    assert_eq!(first["suites"][0]["episodes"], 2, "shard 1/3 of 6 holds episodes 1 and 4");
    assert_eq!(first["episodes"], 6);

    let joined = merged(&[&parts[2], &parts[0], &parts[1]]).unwrap();
    assert!(joined.to_json() == whole.to_json(), "merged shards differ from the unsharded report");
    let merged_dir = dir.path().join("merged");
    joined.write_dir(&merged_dir).unwrap();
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
    let copy = dir.path().join("copy-of-0.json");
    std::fs::copy(&parts[0], &copy).unwrap();

    let err = merged(&[&parts[0], &parts[1], &copy, &parts[2]]).unwrap_err();
    assert!(err.contains("copy-of-0.json") && err.contains("shard-0.json") && err.contains("overlap"), "{err}");
    let err = merged(&[&parts[0], &parts[2]]).unwrap_err();
    assert!(err.contains("missing") && err.contains("shard 1"), "{err}");
    let half = eval(dir.path(), "half.json", Some(Shard::new(1, 2).unwrap()), 0);
    let err = merged(&[&parts[0], &half]).unwrap_err();
    assert!(err.contains("half.json") && err.contains("1/2") && err.contains("0/3"), "{err}");
    let junk = dir.path().join("notes.json");
    std::fs::write(&junk, "{\"hello\": 1}").unwrap();
    let err = merged(&[&parts[0], &junk]).unwrap_err();
    assert!(err.contains("notes.json") && err.contains("not a cavenav report"), "{err}");
}

#[test]
fn merge_refuses_shards_of_different_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let a = eval(dir.path(), "a.json", Some(Shard::new(0, 2).unwrap()), 0);
    let b = eval(dir.path(), "b.json", Some(Shard::new(1, 2).unwrap()), 1);
    let err = merged(&[&a, &b]).unwrap_err();
    assert!(err.contains("b.json") && err.contains("a.json") && err.contains("seed"), "{err}");
}

#[test]
fn impossible_shards_are_refused() {
    let err = "3/3".parse::<Shard>().unwrap_err().to_string();
    assert!(err.contains("3/3") && err.contains("0 to 2"), "{err}");
    let err = "x".parse::<Shard>().unwrap_err().to_string();
    assert!(err.contains("`x`") && err.contains("I/N"), "{err}");
    let err = "1/0".parse::<Shard>().unwrap_err().to_string();
    assert!(err.contains("at least 1"), "{err}");
}

#[test]
fn report_dir_has_table_2_and_both_plots() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report");
    let spec = EvalSpec { suites: vec!["test1".into(), "random".into()], episodes: 6, envs: 2, ..EvalSpec::default() };
    let result = evaluate(&spec, &Silent).unwrap();
    result.write_dir(&report).unwrap();
    assert_eq!(std::fs::read_to_string(report.join("report.json")).unwrap(), result.to_json());
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("| Map | Accuracy | 95% CI | Average Time |"), "{md}");
    for suite in ["test1", "random"] {
        assert_eq!(md.lines().filter(|l| l.starts_with(&format!("| {suite} |"))).count(), 2, "{md}");
    }
    assert!(md.contains("| driver | expert |") && md.contains("| seed | 0 |") && md.contains("Crash"), "{md}");
    for plot in ["success.svg", "steps.svg"] {
        let svg = std::fs::read_to_string(report.join(plot)).unwrap();
        assert_well_formed_svg(&svg, plot);
        assert!(svg.contains("test1") && svg.contains("random"), "{plot} lacks a suite name");
    }
}

#[test]
fn edited_reports_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = eval(dir.path(), "r.json", None, 0);
    let text = std::fs::read_to_string(&path).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let edits: [(&str, Edit); 4] = [
        ("success", |j| j["suites"][0]["success_rate"] = 7.5.into()),
        ("beyond the step limit", |j| j["suites"][0]["results"][0]["steps"] = 1_000_000.into()),
        ("listed twice", |j| {
            let first = j["suites"][0]["results"][0].clone();
            j["suites"][0]["results"][1] = first;
        }),
        ("beyond the run", |j| j["suites"][0]["results"][0]["episode"] = 99.into()),
    ];
    for (needle, edit) in edits {
        let mut edited = json.clone();
        edit(&mut edited);
        let file = dir.path().join("edited.json");
        std::fs::write(&file, serde_json::to_string(&edited).unwrap()).unwrap();
        let err = EvalReport::read_json(&file).unwrap_err().to_string();
        assert!(err.contains("edited.json") && err.contains(needle), "{needle}: {err}");
    }
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

        /// Any bytes, and any valid report with bytes overwritten, load or give an error that
        /// names the file; never a panic.
        #[test]
        fn report_files_never_panic(garbage in proptest::collection::vec(any::<u8>(), 0..512), at in 0usize..4096, byte in any::<u8>()) {
            let dir = tempfile::tempdir().unwrap();
            let file = dir.path().join("report.json");
            std::fs::write(&file, &garbage).unwrap();
            if let Err(e) = EvalReport::read_json(&file) {
                prop_assert!(e.to_string().contains("report.json"), "{}", e);
            }
            let mut valid = run_once().into_bytes();
            let at = at % valid.len();
            valid[at] = byte;
            std::fs::write(&file, &valid).unwrap();
            if let Err(e) = EvalReport::read_json(&file) {
                prop_assert!(e.to_string().contains("report.json"), "{}", e);
            }
        }
    }

    /// One small report's JSON, computed once.
    fn run_once() -> String {
        static JSON: std::sync::OnceLock<String> = std::sync::OnceLock::new();
        JSON.get_or_init(|| {
            let spec = EvalSpec {
                driver: DriverChoice::Oracle,
                suites: vec!["test1".into()],
                episodes: 3,
                envs: 3,
                ..EvalSpec::default()
            };
            evaluate(&spec, &Silent).unwrap().to_json()
        })
        .clone()
    }
}
