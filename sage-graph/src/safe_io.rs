//! The one rule for reading input files and writing outputs, shared by every crate.
//!
//! Every file sage reads comes from outside: a dump folder, a DroidBot run, a dataset
//! someone sent. The readers here hold these rules (docs/reliability.md, "Input
//! files"):
//!
//! - **Regular files only.** A device (`/dev/zero`), a FIFO or a socket is refused by
//!   name *before* it is opened for reading ([`check_regular`]); the file is then opened
//!   with `O_NONBLOCK` (a FIFO swapped in between cannot block the open) and checked
//!   again on the open handle ([`open_regular`]).
//! - **A size cap checked while reading**, not only from the metadata (a device or a
//!   file that grows reports a size that means nothing): [`read_capped`].
//! - **No symbolic link out of its folder** where a file is named by another file
//!   (screenshots, images, dataset folders): [`resolve_inside`].
//! - **Folder walks follow no symlink loop and visit each file once** ([`walk_files`]).
//! - **Outputs are atomic**: written to a temporary file in the target folder and renamed
//!   into place ([`AtomicFile`], [`crate::write_atomic`]).
//! - **Names from outside are printed escaped** ([`shown`]): a file name with terminal
//!   escape codes cannot drive the terminal.
//!
//! ```
//! # let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("a.xml");
//! std::fs::write(&p, "<hierarchy/>").unwrap();
//! let bytes = sage_graph::safe_io::read_capped(&p, 1024, "dump").unwrap();
//! assert_eq!(bytes, b"<hierarchy/>");
//! // Over the cap: refused, naming the file.
//! let e = sage_graph::safe_io::read_capped(&p, 4, "dump").unwrap_err();
//! assert!(e.to_string().contains("a.xml"));
//! ```

use std::collections::HashSet;
use std::fs::{File, Metadata};
use std::io::{Read as _, Write};
use std::path::{Path, PathBuf};

use crate::error::{GraphError, Result};

/// Cap on one DroidBot file (`utg.js`, a state or an event file).
pub const MAX_DROIDBOT_FILE_BYTES: u64 = 256 << 20;
/// Cap on one image file read (a screenshot to copy, judge, embed or send to a model).
pub const MAX_IMAGE_BYTES: u64 = 64 << 20;

fn refused(path: &Path, message: String) -> GraphError {
    GraphError::Refused {
        path: path.to_path_buf(),
        message,
    }
}

/// What kind of non-regular file `m` is, in words.
fn kind_of(m: &Metadata) -> &'static str {
    let t = m.file_type();
    if t.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// Checks, without opening it, that `path` (symbolic links followed) is a regular
/// file; a device, FIFO, socket or folder is refused naming what it is.
pub fn check_regular(path: &Path) -> Result<Metadata> {
    let m = std::fs::metadata(path).map_err(|e| GraphError::io(path, e))?;
    if !m.is_file() {
        return Err(refused(
            path,
            format!("{}, not a regular file: refused", kind_of(&m)),
        ));
    }
    Ok(m)
}

/// Opens a regular file for reading: [`check_regular`] first, then an open that cannot
/// block (`O_NONBLOCK`), then the check again on the open handle (the path may have
/// been replaced in between).
pub fn open_regular(path: &Path) -> Result<File> {
    check_regular(path)?;
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        opts.custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY);
    }
    let f = opts.open(path).map_err(|e| GraphError::io(path, e))?;
    let m = f.metadata().map_err(|e| GraphError::io(path, e))?;
    if !m.is_file() {
        return Err(refused(
            path,
            format!("{}, not a regular file: refused", kind_of(&m)),
        ));
    }
    Ok(f)
}

/// Reads a regular file of at most `max_bytes` ([`open_regular`]); `what` names the
/// kind of file in the message (`dump`, `graph.json`, `screenshot`). The size is
/// checked from the metadata first and then while reading: at most `max_bytes + 1`
/// bytes are ever read.
pub fn read_capped(path: &Path, max_bytes: u64, what: &str) -> Result<Vec<u8>> {
    let f = open_regular(path)?;
    let size = f.metadata().map_err(|e| GraphError::io(path, e))?.len();
    if size > max_bytes {
        return Err(refused(
            path,
            format!("file is {size} bytes, more than the limit of {max_bytes} bytes for a {what}"),
        ));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    f.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| GraphError::io(path, e))?;
    if bytes.len() as u64 > max_bytes {
        return Err(refused(
            path,
            format!("file grew past the limit of {max_bytes} bytes for a {what} while being read"),
        ));
    }
    Ok(bytes)
}

/// [`read_capped`] as UTF-8 text; bytes that are not UTF-8 are refused at their line and
/// column.
pub fn read_text_capped(path: &Path, max_bytes: u64, what: &str) -> Result<String> {
    let bytes = read_capped(path, max_bytes, what)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..at];
        let line = before.split(|b| *b == b'\n').count();
        let start = before
            .iter()
            .rposition(|b| *b == b'\n')
            .map_or(0, |i| i + 1);
        let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
        GraphError::Format {
            path: path.to_path_buf(),
            message: format!("line {line}, column {column}: not valid UTF-8 text"),
        }
    })
}

/// Resolves `path` (symbolic links followed) and checks that it lies inside `root`
/// (also resolved): a screenshot, image or dataset file named by another file may be a
/// link, but not one that leaves the folder it was found in. Returns the resolved path.
pub fn resolve_inside(root: &Path, path: &Path) -> Result<PathBuf> {
    let root_real = std::fs::canonicalize(root).map_err(|e| GraphError::io(root, e))?;
    let real = std::fs::canonicalize(path).map_err(|e| GraphError::io(path, e))?;
    if !real.starts_with(&root_real) {
        return Err(refused(
            path,
            format!(
                "resolves to {}, outside the folder {}: refused",
                shown(&real),
                shown(&root_real)
            ),
        ));
    }
    Ok(real)
}

/// Every file below `root` (sorted) that `keep` accepts, each visited once: symbolic
/// links to folders inside `root` are followed (never one that resolves outside it),
/// but a folder already visited (a link loop, two links
/// to one folder) is not entered again, and a file reached twice (a link to a file of
/// the walk) is listed once, under the first name found in sorted order. Entries that
/// are not regular files are listed too (the reader refuses them by name), so that a
/// FIFO among the dumps is reported rather than skipped in silence.
pub fn walk_files(root: &Path, keep: &dyn Fn(&Path) -> bool) -> Result<Vec<PathBuf>> {
    // Links to folders outside the root are not entered (a link to `/` would walk the
    // machine).
    let root_real = std::fs::canonicalize(root).ok();
    let mut seen_dirs: HashSet<(u64, u64)> = HashSet::new();
    let mut seen_files: HashSet<(u64, u64)> = HashSet::new();
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    if let Ok(m) = std::fs::metadata(root) {
        seen_dirs.insert(file_id(&m));
    }
    while let Some(d) = stack.pop() {
        let rd = std::fs::read_dir(&d).map_err(|e| GraphError::io(&d, e))?;
        let mut entries: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        entries.sort();
        let mut subdirs = Vec::new();
        for q in entries {
            // Follows links; a dangling link is listed for the reader to report.
            let Ok(m) = std::fs::metadata(&q) else {
                if keep(&q) {
                    out.push(q);
                }
                continue;
            };
            if m.is_dir() {
                let linked =
                    std::fs::symlink_metadata(&q).is_ok_and(|l| l.file_type().is_symlink());
                let inside = !linked
                    || match (&root_real, std::fs::canonicalize(&q)) {
                        (Some(r), Ok(real)) => real.starts_with(r),
                        _ => false,
                    };
                if inside && seen_dirs.insert(file_id(&m)) {
                    subdirs.push(q);
                }
            } else if keep(&q) && (!m.is_file() || seen_files.insert(file_id(&m))) {
                out.push(q);
            }
        }
        // Depth first, in sorted order.
        stack.extend(subdirs.into_iter().rev());
    }
    out.sort();
    Ok(out)
}

/// An error of this module as a plain I/O error without the path (for crates whose
/// own `Io { path, source }` variant names the file): the reason a file was refused
/// becomes the error's message.
pub fn into_io_error(e: GraphError) -> std::io::Error {
    match e {
        GraphError::Io { source, .. } => source,
        GraphError::Refused { message, .. } | GraphError::Format { message, .. } => {
            std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
        }
        other => std::io::Error::other(other.to_string()),
    }
}

/// [`open_regular`] with a plain I/O error ([`into_io_error`]).
pub fn open_regular_io(path: &Path) -> std::io::Result<File> {
    open_regular(path).map_err(into_io_error)
}

/// [`read_capped`] with a plain I/O error ([`into_io_error`]).
pub fn read_capped_io(path: &Path, max_bytes: u64, what: &str) -> std::io::Result<Vec<u8>> {
    read_capped(path, max_bytes, what).map_err(into_io_error)
}

/// (device, inode) of a file, to recognise one reached by two names.
fn file_id(m: &Metadata) -> (u64, u64) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt as _;
        (m.dev(), m.ino())
    }
    #[cfg(not(unix))]
    {
        let _ = m;
        (0, 0)
    }
}

/// Whether `a` and `b` name the same existing file (same device and inode, links
/// followed). False when either does not exist.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => file_id(&x) == file_id(&y) && (cfg!(unix) || a == b),
        _ => false,
    }
}

/// A path for a message: control characters (terminal escape codes among them) are
/// printed escaped (`\u{1b}`), so a hostile file name cannot drive the terminal.
pub fn shown(path: &Path) -> String {
    escape_control(&path.to_string_lossy())
}

/// `text` with every control character written as `\u{..}` (`\n` and `\t` included).
pub fn escape_control(text: &str) -> String {
    if !text.chars().any(char::is_control) {
        return text.to_string();
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if c.is_control() {
            out.push_str(&c.escape_unicode().to_string());
        } else {
            out.push(c);
        }
    }
    out
}

/// An output file written atomically: the bytes go to a temporary file in the target
/// folder, and [`AtomicFile::commit`] flushes it to disk and renames it over the target.
/// Dropped without a commit (an error, a panic), the temporary file is removed and the
/// target is left as it was; a process killed meanwhile leaves at most a
/// `.NAME.tmp.PID` file, never a truncated output under its final name.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary file next to `path`.
    pub fn create(path: &Path) -> Result<Self> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
        let file = File::create(&tmp).map_err(|e| GraphError::io(path, e))?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> Result<()> {
        let Some(w) = self.file.take() else {
            return Ok(());
        };
        let res = (|| {
            let f = w
                .into_inner()
                .map_err(std::io::IntoInnerError::into_error)?;
            f.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        if let Err(e) = res {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(GraphError::io(&self.path, e));
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.file {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("file already committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.file {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escape_control_escapes_terminal_codes_only() {
        assert_eq!(escape_control("a\u{1b}[31mb"), "a\\u{1b}[31mb");
        assert_eq!(escape_control("plain é"), "plain é");
    }

    #[cfg(unix)]
    #[test]
    fn devices_and_fifos_are_refused_by_name_before_opening() {
        let e = read_capped(Path::new("/dev/zero"), 1 << 20, "dump").unwrap_err();
        assert!(
            e.to_string().contains("/dev/zero: a character device"),
            "{e}"
        );
    }

    #[test]
    fn an_atomic_file_dropped_without_commit_leaves_the_target_alone() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.jsonl");
        std::fs::write(&p, "old").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"new, half").unwrap();
        }
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"new").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
