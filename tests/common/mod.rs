//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::Path;
use std::sync::Mutex;

use cavenav_runs::Progress;

/// A progress observer that keeps every note and warning, for the tests to read.
#[derive(Default)]
pub struct Log(Mutex<Vec<String>>);

impl Progress for Log {
    fn note(&self, text: &str) {
        self.0.lock().unwrap().push(text.to_string());
    }

    fn warn(&self, text: &str) {
        self.0.lock().unwrap().push(format!("warning: {text}"));
    }
}

impl Log {
    /// Everything heard so far, one line each.
    pub fn text(&self) -> String {
        self.0.lock().unwrap().join("\n")
    }
}

/// Lines of a dataset's episode index.
pub fn episodes(dataset: &Path) -> usize {
    std::fs::read_to_string(dataset.join("meta/episodes.jsonl")).unwrap().lines().count()
}

/// The error's whole message.
pub fn message(e: cavenav_runs::Error) -> String {
    e.to_string()
}
