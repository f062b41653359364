//! Evaluations on a thread of their own, run while the pipeline collects and trains.
//!
//! Collection and training leave a core idle for part of the time: the recorder waits on the
//! disk, and every SGD step has serial parts (batching, the loss, the bookkeeping between
//! layers). An evaluation that needs nothing the running stage makes (the expert's and the
//! oracle's from the start, BC's while DAgger trains) fills those gaps. Each run is
//! deterministic on its own, so neither changes the other's results.

use std::thread::JoinHandle;

use cavenav_core::Silent;

use crate::eval::{evaluate, EvalSpec};
use crate::report::EvalReport;
use crate::{Context, Error, Result};

/// Evaluations that run one after the other on a thread of their own, with a rayon pool of
/// their own as large as the caller's, without progress.
struct BackgroundEvals {
    names: Vec<&'static str>,
    thread: JoinHandle<Result<Vec<EvalReport>>>,
}

impl BackgroundEvals {
    /// Starts evaluating each `(name, args)` in turn.
    fn start(jobs: Vec<(&'static str, EvalSpec)>) -> Result<Self> {
        let names: Vec<&'static str> = jobs.iter().map(|(name, _)| *name).collect();
        let threads = rayon::current_num_threads();
        let thread = std::thread::Builder::new()
            .name("cavenav-eval".into())
            .spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .map_err(|e| Error::Invalid(format!("cannot start the worker threads: {e}")))?;
                pool.install(|| {
                    jobs.iter()
                        .map(|(name, spec)| evaluate(spec, &Silent).with_context(|| format!("evaluating {name}")))
                        .collect()
                })
            })
            .map_err(crate::error::io("cannot start the background evaluation thread"))?;
        Ok(Self { names, thread })
    }

    /// The drivers evaluated, in order.
    fn names(&self) -> &[&'static str] {
        &self.names
    }

    /// Whether every evaluation has ended (or one failed).
    fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Waits for the reports, in the order the jobs were given.
    fn finish(self) -> Result<Vec<(&'static str, EvalReport)>> {
        let what = self.names.join(", ");
        let reports = self
            .thread
            .join()
            .map_err(|_| Error::Invalid(format!("the background evaluation of {what} panicked")))??;
        Ok(self.names.into_iter().zip(reports).collect())
    }
}

/// The background evaluations of a run, and the reports of those that have ended.
#[derive(Default)]
pub(crate) struct Background {
    running: Vec<BackgroundEvals>,
    done: Vec<(&'static str, EvalReport)>,
}

impl Background {
    /// Starts `jobs` on a thread of their own.
    pub(crate) fn start(&mut self, jobs: Vec<(&'static str, EvalSpec)>) -> Result<()> {
        self.running.push(BackgroundEvals::start(jobs)?);
        Ok(())
    }

    /// Collects the evaluations that have ended: an error in one stops the run now, not after
    /// the stages still to come.
    pub(crate) fn poll(&mut self) -> Result<()> {
        let (ended, running): (Vec<_>, Vec<_>) = self.running.drain(..).partition(BackgroundEvals::is_finished);
        self.running = running;
        for evals in ended {
            self.done.extend(evals.finish()?);
        }
        Ok(())
    }

    /// The drivers still being evaluated.
    pub(crate) fn pending(&self) -> Vec<&'static str> {
        self.running.iter().flat_map(|e| e.names().iter().copied()).collect()
    }

    /// Waits for every evaluation; returns all the reports (in the order they ended).
    pub(crate) fn finish(mut self) -> Result<Vec<(&'static str, EvalReport)>> {
        for evals in self.running.drain(..) {
            self.done.extend(evals.finish()?);
        }
        Ok(self.done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expert_on(suite: &str) -> EvalSpec {
        EvalSpec { suites: vec![suite.into()], episodes: 3, envs: 2, ..EvalSpec::default() }
    }

    #[test]
    fn background_reports_are_the_foreground_ones_in_job_order() {
        let mut background = Background::default();
        background.start(vec![("first", expert_on("test1")), ("second", expert_on("test2"))]).unwrap();
        assert_eq!(background.pending(), ["first", "second"]);
        let reports = background.finish().unwrap();
        let names: Vec<&str> = reports.iter().map(|(name, _)| *name).collect();
        assert_eq!(names, ["first", "second"]);
        assert_eq!(reports[0].1, evaluate(&expert_on("test1"), &Silent).unwrap());
        assert_eq!(reports[1].1, evaluate(&expert_on("test2"), &Silent).unwrap());
    }

    #[test]
    fn a_failed_background_evaluation_is_an_error_at_the_next_poll() {
        let mut background = Background::default();
        background.start(vec![("expert", expert_on("no-such-suite"))]).unwrap();
        let error = loop {
            match background.poll() {
                Err(e) => break format!("{e:#}"),
                Ok(()) if background.pending().is_empty() => panic!("the evaluation ended without an error"),
                Ok(()) => std::thread::sleep(std::time::Duration::from_millis(5)),
            }
        };
        assert!(error.contains("evaluating expert") && error.contains("no-such-suite"), "{error}");
        assert!(background.pending().is_empty() && background.finish().unwrap().is_empty());
    }
}
