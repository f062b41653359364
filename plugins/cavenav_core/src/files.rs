//! Reading files whose size is bounded first, so a huge or endless file (a device, a fifo, a
//! file that grows while read) is an error instead of an allocation that aborts the process.

use std::io::Read;
use std::path::Path;

/// Reads the whole file at `path`, refusing one of more than `max_bytes` bytes.
///
/// The size is checked before reading (from the file's metadata) and again while reading, so a
/// file that grows meanwhile is refused too. The error for a file too large is an
/// [`std::io::ErrorKind::InvalidData`] error that gives both sizes; callers name the file.
/// Only regular files are read: a directory, a fifo or a device is refused before it is opened
/// (opening a fifo would wait for a writer forever).
pub fn read_capped(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let kind = std::fs::metadata(path)?.file_type();
    if !kind.is_file() {
        let what = if kind.is_dir() { "a directory" } else { "not a regular file (a fifo, socket or device)" };
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("it is {what}")));
    }
    let file = std::fs::File::open(path)?;
    let len = file.metadata()?.len();
    if len > max_bytes {
        return Err(too_large(len, max_bytes));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64, max_bytes));
    }
    Ok(bytes)
}

/// [`read_capped`], as UTF-8 text.
pub fn read_capped_to_string(path: &Path, max_bytes: u64) -> std::io::Result<String> {
    String::from_utf8(read_capped(path, max_bytes)?)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

/// True when `file` (an open handle) is the file now at `path`: after a lock is taken on a
/// handle, whether another process replaced the file at the path meanwhile. Compares device and
/// inode on Unix; elsewhere only that a file is at the path.
pub fn same_file(file: &std::fs::File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (file.metadata(), std::fs::metadata(path)) {
            (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = file;
        path.exists()
    }
}

fn too_large(len: u64, max_bytes: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("the file holds {len} bytes or more; at most {max_bytes} are read"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_over_the_cap_are_refused() {
        let dir = std::env::temp_dir().join(format!("cavenav-core-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.txt");
        std::fs::write(&path, "hello").unwrap();
        assert_eq!(read_capped_to_string(&path, 5).unwrap(), "hello");
        let err = read_capped(&path, 4).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidData);
        assert!(err.to_string().contains("at most 4"), "{err}");
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(read_capped_to_string(&path, 5).unwrap_err().to_string().contains("UTF-8"));
        assert!(read_capped(&dir, 5).unwrap_err().to_string().contains("directory"));
        // A fifo nobody writes to: refused at once instead of waiting for a writer.
        let fifo = dir.join("fifo.txt");
        if std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()) {
            assert!(read_capped(&fifo, 5).unwrap_err().to_string().contains("fifo"));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
