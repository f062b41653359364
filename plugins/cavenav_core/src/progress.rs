//! How long work tells its caller how far it has come: a small observer that a command line
//! draws as progress bars, a notebook logs, and a test ignores.

/// Hears how a run goes. One task runs at a time: [`Progress::start`] begins it,
/// [`Progress::update`] moves it, [`Progress::finish`] ends it. Notes and warnings may come
/// at any moment. Every method does nothing by default, so an observer implements only what it
/// shows.
pub trait Progress: Send + Sync {
    /// A task of `total` units (episodes, frames, steps) begins; `name` says what it is
    /// (`expert test1`, `epoch 2`, `loading`).
    fn start(&self, name: &str, total: u64) {
        let _ = (name, total);
    }

    /// The current task has done `done` of its units; `status` is a short line to show beside
    /// it (`loss 0.3121`), if any.
    fn update(&self, done: u64, status: Option<&str>) {
        let _ = (done, status);
    }

    /// The current task has ended.
    fn finish(&self) {}

    /// A line for the person running the work: a stage begins, an epoch's figures.
    fn note(&self, text: &str) {
        let _ = text;
    }

    /// Something went wrong but the work goes on (an episode skipped, a setting that does
    /// nothing).
    fn warn(&self, text: &str) {
        let _ = text;
    }
}

/// An observer that shows nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[derive(Default)]
    struct Log(Mutex<Vec<String>>);

    impl Progress for Log {
        fn note(&self, text: &str) {
            self.0.lock().unwrap().push(text.to_string());
        }
    }

    #[test]
    fn an_observer_implements_only_what_it_shows() {
        let log = Log::default();
        let observer: &dyn Progress = &log;
        observer.start("task", 3);
        observer.update(1, Some("status"));
        observer.note("hello");
        observer.finish();
        assert_eq!(*log.0.lock().unwrap(), ["hello"]);
        Silent.warn("ignored");
    }
}
