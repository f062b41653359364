//! The writer thread: episodes are encoded, written and synced off the simulation thread, in
//! the order they are sent, each under the episode index it is sent with; closing the thread
//! finishes the writer (which puts the index in episode order).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

use crate::{DatasetError, DatasetWriter, EpisodeFrames, EpisodeMeta};

/// Episodes that may wait for the thread before `send` blocks (each is at most a few tens of
/// MB: 2000 frames of a 64x64 image).
pub(crate) const QUEUE: usize = 2;

/// One episode to write: its index in the dataset, its description and its frames.
type Job = (u64, EpisodeMeta, EpisodeFrames);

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
        let (jobs, queue) = sync_channel::<Job>(QUEUE);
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
                for (index, meta, frames) in queue {
                    writer.write_episode_at(index, &meta, &frames).map_err(fail)?;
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

    /// Queues an episode, to be written as episode `index`; false when the thread has stopped
    /// (after a write error, or `close`).
    pub(crate) fn send(&self, index: u64, meta: EpisodeMeta, frames: EpisodeFrames) -> bool {
        if self.progress.failed.load(Ordering::Acquire) {
            return false;
        }
        self.jobs.as_ref().is_some_and(|jobs| jobs.send((index, meta, frames)).is_ok())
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
