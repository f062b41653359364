//! The training frames' images, kept in a temporary file rather than in memory: training reads
//! each mini-batch's images back with positional reads, so resident memory does not grow with
//! the number of frames (the kernel's page cache, which is not the process's memory, keeps the
//! file's hot pages).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::TrainError;

/// Fixed-size records (one sample's image bytes each) in an anonymous temporary file: the file
/// has no name, so nothing is left behind when the process ends, however it ends.
#[derive(Debug)]
pub(crate) struct Spool {
    file: File,
    /// The folder the file is in, for messages.
    dir: PathBuf,
    record: usize,
    len: usize,
    /// Records the current load will hold in all, for messages.
    planned: usize,
}

impl Spool {
    /// An empty spool of `record`-byte records in `dir`, or in the system's temporary folder when
    /// `dir` is none or cannot hold one (a read-only dataset).
    pub(crate) fn create(dir: Option<&Path>, record: usize) -> Result<Self, TrainError> {
        let temp = std::env::temp_dir();
        let made = match dir.map(|d| (d, tempfile::tempfile_in(d))) {
            Some((d, Ok(file))) => Ok((file, d.to_path_buf())),
            _ => tempfile::tempfile_in(&temp).map(|file| (file, temp.clone())),
        };
        let (file, dir) = made.map_err(|source| TrainError::Spool {
            dir: dir.unwrap_or(&temp).display().to_string(),
            what: String::from("create it"),
            source,
        })?;
        Ok(Self { file, dir, record, len: 0, planned: 0 })
    }

    /// A copy, in a file of its own in the same folder.
    pub(crate) fn try_clone(&self) -> Result<Self, TrainError> {
        let mut copy = Self::create(Some(&self.dir), self.record)?;
        let bytes = (self.len * self.record) as u64;
        let mut from = &self.file;
        let copied = from.seek(SeekFrom::Start(0)).and_then(|_| std::io::copy(&mut from.take(bytes), &mut copy.file));
        copied.map_err(|source| TrainError::Spool {
            dir: self.dir.display().to_string(),
            what: format!("copy {}", size(bytes as usize)),
            source,
        })?;
        copy.len = self.len;
        Ok(copy)
    }

    /// Says that `more` records are on their way (for the message if they do not fit).
    pub(crate) fn plan(&mut self, more: usize) {
        self.planned = self.len.saturating_add(more);
    }

    /// Appends the records in `bytes` (a whole number of them).
    pub(crate) fn append(&mut self, bytes: &[u8]) -> Result<(), TrainError> {
        debug_assert_eq!(bytes.len() % self.record.max(1), 0, "whole records");
        let n = bytes.len().checked_div(self.record).unwrap_or(0);
        let written =
            self.file.seek(SeekFrom::Start((self.len * self.record) as u64)).and_then(|_| self.file.write_all(bytes));
        written.map_err(|source| TrainError::Spool {
            dir: self.dir.display().to_string(),
            what: {
                let frames = self.planned.max(self.len + n);
                format!("write the images of {frames} frames ({})", size(frames * self.record))
            },
            source,
        })?;
        self.len += n;
        Ok(())
    }

    /// Reads record `i` (which must exist) into `buf`, a record long.
    pub(crate) fn read(&self, i: usize, buf: &mut [u8]) -> Result<(), TrainError> {
        debug_assert!(i < self.len && buf.len() == self.record, "record {i} of {}", self.len);
        read_at(&self.file, buf, (i * self.record) as u64).map_err(|source| TrainError::Spool {
            dir: self.dir.display().to_string(),
            what: format!("read frame {i} back"),
            source,
        })
    }
}

/// `bytes` in MB or GB.
fn size(bytes: usize) -> String {
    match bytes as f64 {
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b => format!("{:.1} MB", b / 1e6),
    }
}

#[cfg(unix)]
fn read_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(windows)]
fn read_at(file: &File, mut buf: &mut [u8], mut offset: u64) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match file.seek_read(buf, offset)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            n => {
                buf = &mut buf[n..];
                offset += n as u64;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_read_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut spool = Spool::create(Some(dir.path()), 3).unwrap();
        spool.append(&[1, 2, 3]).unwrap();
        spool.append(&[4, 5, 6, 7, 8, 9]).unwrap();
        let mut buf = [0; 3];
        spool.read(2, &mut buf).unwrap();
        assert_eq!(buf, [7, 8, 9]);
        let copy = spool.try_clone().unwrap();
        spool.append(&[0, 0, 0]).unwrap();
        copy.read(0, &mut buf).unwrap();
        assert_eq!((buf, copy.len), ([1, 2, 3], 3));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "the file has no name");
    }

    #[test]
    fn a_folder_that_cannot_hold_it_falls_back_to_the_temporary_folder() {
        let spool = Spool::create(Some(Path::new("/nonexistent/cavenav")), 4).unwrap();
        assert_eq!(spool.dir, std::env::temp_dir());
    }
}
