//! Hostile traces: arbitrary or mutated trace files never panic and either load (then a
//! replay of them ends: bounded ticks, one quit) or give an error naming the file and line.

use cavenav_teleop::{Trace, TraceError, MAX_TRACE_TICK};
use proptest::prelude::*;

const HEADER: &str = r#"{"format":"cavenav-teleop-trace","version":1,"session":{"preset":"paper","suite":"test1","seed":3,"episodes":null,"model":null,"train_seed":0,"learning_rate":0.01}}"#;

fn valid_trace() -> String {
    [
        HEADER,
        r#"{"tick":0,"event":{"type":"key","key":"r","pressed":true}}"#,
        r#"{"tick":1,"event":{"type":"key","key":"w","pressed":true}}"#,
        r#"{"tick":30,"event":{"type":"key","key":"e","pressed":true}}"#,
        r#"{"tick":31,"event":{"type":"pad_connected","pad":0,"name":"pad"}}"#,
        r#"{"tick":45,"event":{"type":"training_done","round":1}}"#,
        r#"{"tick":81,"event":{"type":"quit"}}"#,
    ]
    .iter()
    .map(|l| format!("{l}\n"))
    .collect()
}

fn load(text: &[u8]) -> Result<Trace, TraceError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fuzz.jsonl");
    std::fs::write(&path, text).unwrap();
    Trace::load(&path)
}

fn check(result: Result<Trace, TraceError>) -> Result<(), TestCaseError> {
    match result {
        Ok(trace) => {
            prop_assert!(trace.last_tick() <= MAX_TRACE_TICK);
            prop_assert!(trace.records.windows(2).all(|w| w[0].tick <= w[1].tick));
        }
        Err(e) => prop_assert!(e.to_string().contains("fuzz.jsonl"), "{}", e),
    }
    Ok(())
}

#[test]
fn the_valid_trace_loads() {
    assert_eq!(load(valid_trace().as_bytes()).unwrap().records.len(), 6);
}

#[test]
fn pad_axes_beyond_one_are_refused() {
    for (value, loads) in [("0.93", true), ("-1.0", true), ("1.5", false), ("1e39", false), ("-7", false)] {
        let line =
            format!(r#"{{"tick":2,"event":{{"type":"pad_axis","pad":0,"axis":"left_stick_y","value":{value}}}}}"#);
        let trace = valid_trace();
        let mut lines: Vec<&str> = trace.lines().collect();
        lines.insert(3, &line);
        let result = load((lines.join("\n") + "\n").as_bytes());
        match result {
            Ok(_) => assert!(loads, "value {value} loaded"),
            Err(e) => assert!(!loads && e.to_string().contains("pad axis"), "value {value}: {e}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        check(load(&bytes))?;
    }

    #[test]
    fn mutated_traces_never_panic(
        edits in prop::collection::vec((any::<usize>(), prop::sample::select(b"{}[]\":,0123456789\n xq".to_vec())), 1..6),
    ) {
        let mut bytes = valid_trace().into_bytes();
        for (at, value) in edits {
            let at = at % bytes.len();
            bytes[at] = value;
        }
        check(load(&bytes))?;
    }

    #[test]
    fn any_ticks_and_rounds_load_only_when_consistent(
        events in prop::collection::vec((any::<u64>(), 0u8..4, 0u32..3), 0..8),
    ) {
        let mut text = format!("{HEADER}\n");
        for (tick, kind, round) in &events {
            let tick = tick % (MAX_TRACE_TICK * 2);
            let event = match kind {
                0 => r#"{"type":"key","key":"e","pressed":true}"#.to_string(),
                1 => format!(r#"{{"type":"training_done","round":{round}}}"#),
                2 => r#"{"type":"key","key":"escape","pressed":true}"#.to_string(),
                _ => r#"{"type":"quit"}"#.to_string(),
            };
            text.push_str(&format!("{{\"tick\":{tick},\"event\":{event}}}\n"));
        }
        check(load(text.as_bytes()))?;
    }
}
