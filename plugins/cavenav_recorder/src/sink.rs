//! The writer thread: episodes are encoded and written off the simulation thread, in the
//! order they are sent, each under the episode index it is sent with. `send` returns once its
//! episode is staged (in the operating system's hands, so a killed process keeps it); the
//! thread syncs staged episodes to disk whenever no new one waits. Closing the thread finishes
//! the writer (which puts the index in order).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use crate::{DatasetError, DatasetWriter, EpisodeFrames, EpisodeMeta};

/// One episode to write: its index in the dataset, its description, its frames, and where to
/// say that it is staged.
type Job = (u64, EpisodeMeta, EpisodeFrames, SyncSender<()>);

/// What the thread has done so far, readable while it runs.
#[derive(Debug, Default)]
pub(crate) struct Progress {
    pub(crate) episodes: AtomicU64,
    pub(crate) frames: AtomicU64,
    pub(crate) failed: AtomicBool,
    pub(crate) error: Mutex<Option<String>>,
}

/// Handle on the writer thread.
#[derive(Debug)]
pub(crate) struct Sink {
    jobs: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<Result<u64, DatasetError>>>,
    progress: Arc<Progress>,
}

impl Sink {
    /// Starts the thread that owns `writer`.
    pub(crate) fn start(mut writer: DatasetWriter) -> Result<Self, DatasetError> {
        let (jobs, queue) = sync_channel::<Job>(1);
        let progress = Arc::new(Progress::default());
        let shared = Arc::clone(&progress);
        let thread = std::thread::Builder::new()
            .name("cavenav-recorder".into())
            .spawn(move || {
                let fail = |e: DatasetError| {
                    *shared.error.lock().unwrap_or_else(PoisonError::into_inner) = Some(e.to_string());
                    shared.failed.store(true, Ordering::Release);
                    e
                };
                while let Some((index, meta, frames, staged)) = next_job(&queue, &mut writer).map_err(fail)? {
                    let written = writer.stage_episode_at(index, &meta, &frames).map_err(fail);
                    // Answered after a failure too: `send` reads it from `failed`.
                    let _ = staged.send(());
                    written?;
                    shared.episodes.fetch_add(1, Ordering::Relaxed);
                    shared.frames.fetch_add(frames.len() as u64, Ordering::Relaxed);
                }
                writer.finish().map_err(fail)
            })
            .map_err(|e| DatasetError::Recorder(format!("cannot start the writer thread: {e}")))?;
        Ok(Self { jobs: Some(jobs), thread: Some(thread), progress })
    }

    /// Progress counters.
    pub(crate) fn progress(&self) -> &Progress {
        &self.progress
    }

    /// Writes an episode as episode `index` and waits until it is staged; false when it could
    /// not be (the thread stopped after a write error, or `close`).
    pub(crate) fn send(&self, index: u64, meta: EpisodeMeta, frames: EpisodeFrames) -> bool {
        if self.progress.failed.load(Ordering::Acquire) {
            return false;
        }
        let (staged, done) = sync_channel(1);
        let sent = self.jobs.as_ref().is_some_and(|jobs| jobs.send((index, meta, frames, staged)).is_ok());
        sent && done.recv().is_ok() && !self.progress.failed.load(Ordering::Acquire)
    }

    /// Waits for every queued episode to be written and the writer to finish; returns the
    /// dataset's episode count, or the write error that stopped the thread. A second call
    /// reports a closed sink.
    pub(crate) fn close(&mut self) -> Result<u64, DatasetError> {
        self.jobs = None;
        let thread = self.thread.take().ok_or_else(|| DatasetError::Recorder("already finished".into()))?;
        thread.join().unwrap_or_else(|_| Err(DatasetError::Recorder("the writer thread panicked".into())))
    }
}

/// The next episode to write, syncing the staged ones first whenever none waits; `None` once
/// the sink is closed.
fn next_job(queue: &Receiver<Job>, writer: &mut DatasetWriter) -> Result<Option<Job>, DatasetError> {
    match queue.try_recv() {
        Ok(job) => Ok(Some(job)),
        Err(TryRecvError::Disconnected) => Ok(None),
        Err(TryRecvError::Empty) => {
            writer.sync()?;
            Ok(queue.recv().ok())
        }
    }
}
