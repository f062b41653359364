//! The command line as a user meets it: bad input gets a clear message and a non-zero exit.

use std::process::{Command, Output};

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav")).args(args).output().expect("the binary runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `args`, expects failure, and returns stderr.
fn fails(args: &[&str]) -> String {
    let out = cavenav(args);
    assert!(!out.status.success(), "{args:?} should fail; stdout: {}", String::from_utf8_lossy(&out.stdout));
    let err = stderr(&out);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

#[test]
fn help_lists_the_subcommands() {
    let out = cavenav(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["eval", "render", "map", "bench"] {
        assert!(text.contains(sub), "--help lacks {sub}: {text}");
    }
}

#[test]
fn unknown_suite_is_named() {
    let err = fails(&["eval", "--suite", "moon", "--episodes", "1"]);
    assert!(err.contains("moon") && err.contains("test1"), "{err}");
}

#[test]
fn zero_episodes_is_refused() {
    let err = fails(&["eval", "--suite", "test1", "--episodes", "0"]);
    assert!(err.contains("--episodes"), "{err}");
}

#[test]
fn bad_preset_key_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[agent]\nwheels = 4\n").unwrap();
    let err = fails(&["eval", "--suite", "test1", "--episodes", "1", "--preset", path.to_str().unwrap()]);
    assert!(err.contains("wheels") && err.contains("bad.toml"), "{err}");
}

#[test]
fn impossible_preset_value_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, "[lidar]\nrays = 0\n").unwrap();
    let err = fails(&["eval", "--suite", "test1", "--episodes", "1", "--preset", path.to_str().unwrap()]);
    assert!(err.contains("lidar.rays"), "{err}");
}

#[test]
fn missing_preset_file_is_named() {
    let err = fails(&["eval", "--suite", "test1", "--episodes", "1", "--preset", "nope.toml"]);
    assert!(err.contains("nope.toml"), "{err}");
}

#[test]
fn bad_map_files_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &str)] = &[
        ("unknown.txt", "#####\n#S.x#\n#####\n", "x"),
        ("ragged.txt", "#####\n#S..#\n####\n", "row"),
        ("nostart.txt", "#####\n#...#\n#####\n", "start"),
        ("wallstart.txt", "; start = 0.5 0.5\n#####\n#...#\n#####\n", "wall"),
        ("nofree.txt", "###\n###\n", "free"),
    ];
    for (name, text, needle) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = fails(&["eval", "--suite", path.to_str().unwrap(), "--episodes", "1"]);
        assert!(err.contains(name), "{name}: message does not name the file: {err}");
        assert!(err.to_lowercase().contains(needle), "{name}: expected `{needle}` in: {err}");
    }
}

#[test]
fn eval_writes_a_json_report() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("r.json");
    let out = cavenav(&[
        "eval",
        "--driver",
        "oracle",
        "--suite",
        "test1",
        "--episodes",
        "3",
        "--envs",
        "2",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let suite = &report["suites"][0];
    assert_eq!(suite["name"], "test1");
    assert_eq!(suite["episodes"], 3);
    for key in ["success_rate", "ci95", "mean_steps_success", "outcomes"] {
        assert!(suite.get(key).is_some(), "report lacks {key}");
    }
    let o = &suite["outcomes"];
    let total = o["goal"].as_u64().unwrap() + o["crash"].as_u64().unwrap() + o["timeout"].as_u64().unwrap();
    assert_eq!(total, 3);
}

#[test]
fn map_command_writes_text_and_png() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["txt", "png"] {
        let path = dir.path().join(format!("m.{ext}"));
        let out = cavenav(&["map", "--generator", "caves", "--seed", "3", "--out", path.to_str().unwrap()]);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
    }
    let err = fails(&["map", "--generator", "spiral", "--out", dir.path().join("x.txt").to_str().unwrap()]);
    assert!(err.contains("spiral") && err.contains("winding"), "{err}");
    // A text map converts to PNG and back to the same text.
    let (txt, png, back) = (dir.path().join("m.txt"), dir.path().join("c.png"), dir.path().join("back.txt"));
    for (from, to) in [(&txt, &png), (&png, &back)] {
        let out = cavenav(&["map", "--from", from.to_str().unwrap(), "--out", to.to_str().unwrap()]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let cells = |p: &std::path::Path| cavenav_world::load_map(p).unwrap().cells().to_vec();
    assert_eq!(cells(&txt), cells(&back), "text -> PNG -> text keeps every cell");
}

#[test]
fn map_command_draws_every_mine_family() {
    // Each family at its preset size (mixed: 120 x 90), the same map for the same seed.
    let dir = tempfile::tempdir().unwrap();
    for family in ["pillars", "drifts", "loops", "chambers", "ramps", "pinches", "mixed"] {
        let (a, b) = (dir.path().join(format!("{family}.png")), dir.path().join(format!("{family}.txt")));
        for path in [&a, &b] {
            let out = cavenav(&["map", "--generator", family, "--seed", "5", "--out", path.to_str().unwrap()]);
            assert!(out.status.success(), "{family}: {}", stderr(&out));
        }
        let (png, txt) = (cavenav_world::load_map(&a).unwrap(), cavenav_world::load_map(&b).unwrap());
        assert_eq!(png.cells(), txt.cells(), "{family}");
        let size = if family == "mixed" { (120, 90) } else { (80, 60) };
        assert_eq!((txt.width(), txt.height()), size, "{family}");
    }
}

#[test]
fn gpu_sensors_give_the_same_report_as_cpu() {
    // Skips loudly without an adapter, unless CAVENAV_REQUIRE_GPU=1 (as in CI).
    if cavenav_gpu::testing::gpu_or_skip("gpu_sensors_give_the_same_report_as_cpu").is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut reports = Vec::new();
    for sensors in ["cpu", "gpu"] {
        let json = dir.path().join(format!("{sensors}.json"));
        let out = cavenav(&[
            "eval",
            "--driver",
            "expert",
            "--suite",
            "test2,random",
            "--episodes",
            "4",
            "--envs",
            "4",
            "--sensors",
            sensors,
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{sensors}: {}", stderr(&out));
        reports.push(std::fs::read(&json).unwrap());
    }
    assert!(reports[0] == reports[1], "--sensors gpu and cpu reports differ");
}

#[test]
fn same_command_gives_a_byte_identical_report() {
    let dir = tempfile::tempdir().unwrap();
    let mut reports = Vec::new();
    for (i, envs) in ["1", "3"].iter().enumerate() {
        let json = dir.path().join(format!("r{i}.json"));
        let out = cavenav(&[
            "eval",
            "--suite",
            "test1,caves",
            "--episodes",
            "3",
            "--envs",
            envs,
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        reports.push(std::fs::read(&json).unwrap());
    }
    assert!(reports[0] == reports[1], "reports differ between --envs 1 and --envs 3");
}

#[test]
fn render_dumps_identical_frames_on_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut runs = Vec::new();
    for run in ["a", "b"] {
        let out_dir = dir.path().join(run);
        let out = cavenav(&[
            "render",
            "--suite",
            "random",
            "--episode",
            "2",
            "--steps",
            "30",
            "--every",
            "10",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&out_dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
            })
            .collect();
        files.sort();
        runs.push(files);
    }
    let names: Vec<&str> = runs[0].iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "camera_00000.png",
            "camera_00010.png",
            "camera_00020.png",
            "topdown_00000.png",
            "topdown_00010.png",
            "topdown_00020.png"
        ]
    );
    assert!(runs[0] == runs[1], "two renders of the same episode differ");
}

#[test]
fn a_policy_needs_its_model_and_the_reflex_flags_need_a_policy() {
    let err = fails(&["eval", "--driver", "policy", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--model"), "{err}");
    let err = fails(&["eval", "--nudge-oscillation", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--nudge-oscillation") && err.contains("--driver policy"), "{err}");
    let err = fails(&["eval", "--no-contact-guard", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--no-contact-guard") && err.contains("--driver policy"), "{err}");
    // collect takes the same rules for its policy rollouts, and refuses them for the expert
    // before it writes anything.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demos");
    let err = fails(&[
        "collect",
        "--no-contact-guard",
        "--suite",
        "test1",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("--no-contact-guard") && err.contains("--driver policy"), "{err}");
    assert!(!out.exists(), "nothing was written");
}

#[test]
fn out_of_range_counts_name_their_flag() {
    for (args, flag) in [
        (&["eval", "--episodes", "10000000000000"][..], "--episodes"),
        (&["eval", "--envs", "0"][..], "--envs"),
        (&["eval", "--envs", "100000000"][..], "--envs"),
        (&["bench", "--agent-steps", "0"][..], "--agent-steps"),
        (&["--threads", "0", "eval"][..], "--threads"),
        (&["--threads", "100000", "eval"][..], "--threads"),
        (&["pipeline", "--demos", "random=0"][..], "--demos"),
    ] {
        let err = fails(args);
        assert!(err.contains(flag), "{args:?}: {err}");
    }
}

mod flag_ranges {
    use clap::Parser;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// Any value of a count flag parses or is refused naming the flag; never a panic.
        #[test]
        fn counts_are_parsed_or_refused_by_name(
            flag in prop::sample::select(vec!["--episodes", "--envs", "--seed", "--threads", "--shard"]),
            value in prop_oneof![any::<i64>().prop_map(|v| v.to_string()), "[0-9/x.][0-9/x.-]{0,23}", Just(String::new())],
        ) {
            let args = ["cavenav", "eval", flag, value.as_str()];
            if let Err(e) = cavenav::cli::Cli::try_parse_from(args) {
                let text = e.to_string();
                prop_assert!(text.contains(flag) || text.contains(&value) , "{args:?}: {text}");
            }
        }
    }
}

#[test]
fn a_cause_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.txt");
    let out = dir.path().join("o.png");
    let err = fails(&["map", "--from", missing.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(err.contains("missing.txt"), "{err}");
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}
