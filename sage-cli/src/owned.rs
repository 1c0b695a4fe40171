//! Output folders and what a command owns in them (docs/reliability.md, "Outputs").
//!
//! A command that writes into a folder (`sage dataset build --out`, `sage explore
//! --out`, `sage demo --out`, `sage learn train --out`) keeps a manifest there,
//! [`MANIFEST`], listing every file it wrote. The rule:
//!
//! - a missing or empty folder is written;
//! - a folder with the manifest of the same command is written again, and when the
//!   command ends, the files of the earlier manifest that it did not write again
//!   (stale files of an earlier export or run) are removed; files the manifest does not
//!   list (yours) are left alone;
//! - a non-empty folder without such a manifest (nothing there is known to be the
//!   command's) is refused before anything is read or written, naming a file in it; so
//!   is a folder whose manifest is another command's.
//!
//! What the command wrote is told by the files themselves: every output is written to a
//! temporary file and renamed into place, which gives it a new inode, so a file whose
//! identity (device, inode, modification time) changed, or that is new, was written by
//! the command. While the command runs the manifest says it is incomplete; a folder
//! whose manifest is incomplete (its writer was killed) is owned whole by the next run
//! of the same command. Only files found by walking the folder (symbolic links are
//! never followed) are ever removed, whatever the manifest says; the model's response
//! cache (`.sage-cache/`) is kept across runs and never counted.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use sage_graph::safe_io::shown;
use serde::{Deserialize, Serialize};

/// The manifest's file name in an output folder.
pub const MANIFEST: &str = ".sage-manifest.json";

/// The model's response cache under an output folder: kept across runs, never stale.
const CACHE: &str = ".sage-cache";

/// `format_version` of the manifest.
const MANIFEST_VERSION: u32 = 1;

/// Folders deeper than this are not walked (no output of sage is that deep).
const MAX_DEPTH: usize = 32;

#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    format_version: u32,
    /// The command that owns the folder (`dataset build`, `explore`, ...).
    command: String,
    /// False while the command runs (or when it was killed).
    complete: bool,
    /// The files it wrote, relative to the folder, `/`-separated, sorted.
    files: Vec<String>,
}

/// A file's identity: changes when it is replaced.
type Identity = (u64, u64, i64, i64);

fn identity(m: &std::fs::Metadata) -> Identity {
    use std::os::unix::fs::MetadataExt as _;
    (m.dev(), m.ino(), m.mtime(), m.mtime_nsec())
}

/// Every entry of `root` that is not a folder (files, links, devices...), relative and
/// `/`-separated, with its identity; folders reached through a link are not entered.
fn walk(root: &Path) -> anyhow::Result<HashMap<String, Identity>> {
    let mut out = HashMap::new();
    let mut stack = vec![(root.to_path_buf(), String::new(), 0usize)];
    while let Some((dir, rel, depth)) = stack.pop() {
        let entries = std::fs::read_dir(&dir)
            .with_context(|| format!("reading the folder {}", shown(&dir)))?;
        for e in entries {
            let e = e.with_context(|| format!("reading the folder {}", shown(&dir)))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let r = if rel.is_empty() {
                name.clone()
            } else {
                format!("{rel}/{name}")
            };
            if r == MANIFEST || r == CACHE {
                continue;
            }
            let m = std::fs::symlink_metadata(e.path())
                .with_context(|| format!("reading {}", shown(&e.path())))?;
            if m.is_dir() {
                if depth < MAX_DEPTH {
                    stack.push((e.path(), r, depth + 1));
                }
            } else {
                out.insert(r, identity(&m));
            }
        }
    }
    Ok(out)
}

/// An output folder a command writes into, with what it owned before; see the module.
#[derive(Debug)]
pub struct OwnedDir {
    root: PathBuf,
    command: String,
    flag: String,
    before: HashMap<String, Identity>,
    owned: BTreeSet<String>,
    keep_owned: bool,
}

impl OwnedDir {
    /// Opens `root` (created when missing) for `command` (`flag` names it in errors):
    /// refuses it as the module says, then marks the manifest incomplete.
    ///
    /// # Errors
    /// A non-empty folder without the command's manifest, another command's folder, a
    /// path that is not a folder, or I/O errors.
    pub fn open(root: &Path, command: &str, flag: &str) -> anyhow::Result<Self> {
        Self::open_with(root, command, flag, false)
    }

    /// [`OwnedDir::open`] for a command that continues its own earlier work in `root`
    /// (`sage explore --resume`): the folder may hold files without a manifest (a run
    /// of an older build), which are all the command's, and none of the earlier files
    /// is removed at the end.
    ///
    /// # Errors
    /// As [`OwnedDir::open`], except for the missing manifest.
    pub fn continue_in(root: &Path, command: &str, flag: &str) -> anyhow::Result<Self> {
        Self::open_with(root, command, flag, true)
    }

    fn open_with(root: &Path, command: &str, flag: &str, resume: bool) -> anyhow::Result<Self> {
        match std::fs::symlink_metadata(root) {
            Ok(m) if m.is_dir() => {}
            Ok(m) if m.file_type().is_symlink() && root.is_dir() => {}
            Ok(_) => bail!("{flag} {}: exists and is not a folder", shown(root)),
            Err(_) => std::fs::create_dir_all(root)
                .with_context(|| format!("{flag} {}: creating the folder", shown(root)))?,
        }
        let before = walk(root).with_context(|| format!("{flag} {}", shown(root)))?;
        let mpath = root.join(MANIFEST);
        let manifest = if std::fs::symlink_metadata(&mpath).is_ok() {
            let text = sage_graph::safe_io::read_text_capped(&mpath, 64 << 20, "manifest")
                .with_context(|| format!("{flag} {}", shown(root)))?;
            let m: Manifest = serde_json::from_str(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}: line {}, column {}: {e}; remove it or give another folder",
                    shown(&mpath),
                    e.line(),
                    e.column()
                )
            })?;
            if m.format_version != MANIFEST_VERSION {
                bail!(
                    "{}: field format_version: version {} is not supported (this build reads {MANIFEST_VERSION})",
                    shown(&mpath),
                    m.format_version
                );
            }
            if m.command != command {
                bail!(
                    "{flag} {}: the folder holds the output of `sage {}`, not of `sage {command}`; refusing to write into it (give another folder)",
                    shown(root),
                    m.command
                );
            }
            Some(m)
        } else {
            None
        };
        let owned: BTreeSet<String> = match &manifest {
            // A run that did not finish owns everything it may have written.
            Some(m) if !m.complete => before.keys().cloned().collect(),
            Some(m) => m.files.iter().cloned().collect(),
            None if resume => before.keys().cloned().collect(),
            None => {
                if let Some(first) = before.keys().min() {
                    bail!(
                        "{flag} {}: the folder is not empty ({} files, e.g. {}) and holds no {MANIFEST} of an earlier `sage {command}`, so nothing in it is known to be this command's: refusing to write into it; give an empty or new folder",
                        shown(root),
                        before.len(),
                        sage_graph::safe_io::escape_control(first)
                    );
                }
                BTreeSet::new()
            }
        };
        let dir = OwnedDir {
            root: root.to_path_buf(),
            command: command.to_string(),
            flag: flag.to_string(),
            before,
            owned,
            keep_owned: resume,
        };
        dir.write_manifest(false, dir.owned.iter().cloned().collect())?;
        Ok(dir)
    }

    fn write_manifest(&self, complete: bool, files: Vec<String>) -> anyhow::Result<()> {
        let m = Manifest {
            format_version: MANIFEST_VERSION,
            command: self.command.clone(),
            complete,
            files,
        };
        let text = serde_json::to_string_pretty(&m)? + "\n";
        let path = self.root.join(MANIFEST);
        sage_graph::write_atomic(&path, text.as_bytes())
            .with_context(|| format!("{} {}: writing {MANIFEST}", self.flag, shown(&self.root)))
    }

    /// Ends the command's writing: removes the stale files (owned before, found by the
    /// walk at open, not written since) unless the folder was continued, and writes the
    /// complete manifest. Returns the files removed.
    ///
    /// # Errors
    /// I/O errors walking the folder, removing a file or writing the manifest.
    pub fn finish(self) -> anyhow::Result<Vec<String>> {
        let now =
            walk(&self.root).with_context(|| format!("{} {}", self.flag, shown(&self.root)))?;
        let written: BTreeSet<String> = now
            .iter()
            .filter(|(k, id)| self.before.get(*k) != Some(id))
            .map(|(k, _)| k.clone())
            .collect();
        let mut removed = Vec::new();
        let mut files = written.clone();
        for f in &self.owned {
            if written.contains(f) || !now.contains_key(f) {
                continue;
            }
            if self.keep_owned || !self.before.contains_key(f) {
                files.insert(f.clone());
                continue;
            }
            // Found by the walk (never through a link), unchanged since: stale.
            let path = self.root.join(f);
            std::fs::remove_file(&path)
                .with_context(|| format!("removing the stale file {}", shown(&path)))?;
            removed.push(f.clone());
            // Folders left empty go too (a failure means the folder is not empty).
            let mut parent = path.parent();
            while let Some(p) = parent {
                if p == self.root || std::fs::remove_dir(p).is_err() {
                    break;
                }
                parent = p.parent();
            }
        }
        self.write_manifest(true, files.into_iter().collect())?;
        Ok(removed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(p: &Path, text: &str) {
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).unwrap();
        }
        sage_graph::write_atomic(p, text.as_bytes()).unwrap();
    }

    #[test]
    fn a_second_export_removes_the_stale_files_of_the_first_and_keeps_yours() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("ds");
        let o = OwnedDir::open(&out, "dataset build", "--out").unwrap();
        write(&out.join("train.json"), "[]");
        write(&out.join("images/a/s1.png"), "png");
        write(&out.join("images/a/s2.png"), "png");
        assert!(o.finish().unwrap().is_empty());
        // Yours, beside the export: never touched.
        write(&out.join("notes.txt"), "mine");
        let o = OwnedDir::open(&out, "dataset build", "--out").unwrap();
        write(&out.join("train.jsonl"), "");
        write(&out.join("images/a/s1.png"), "png2");
        let mut removed = o.finish().unwrap();
        removed.sort();
        assert_eq!(removed, ["images/a/s2.png", "train.json"]);
        assert!(out.join("notes.txt").exists() && out.join("images/a/s1.png").exists());
        let m: Manifest =
            serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST)).unwrap()).unwrap();
        assert!(m.complete);
        assert_eq!(m.files, ["images/a/s1.png", "train.jsonl"]);
        // Another command's folder, and a foreign non-empty folder, are refused.
        let e = OwnedDir::open(&out, "explore", "--out").unwrap_err();
        assert!(e.to_string().contains("`sage dataset build`"), "{e}");
        let foreign = d.path().join("foreign");
        write(&foreign.join("x\u{1b}[2J.txt"), "x");
        let e = OwnedDir::open(&foreign, "dataset build", "--out")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not empty") && e.contains("\\u{1b}[2J"), "{e}");
        assert!(foreign.join("x\u{1b}[2J.txt").exists());
        assert!(!foreign.join(MANIFEST).exists());
    }

    #[test]
    fn a_killed_run_is_owned_whole_and_a_continued_one_keeps_its_files() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("run");
        let o = OwnedDir::open(&out, "explore", "--out").unwrap();
        write(&out.join("graph.json"), "{}");
        write(&out.join("screens/s0.png"), "png");
        drop(o); // killed: the manifest stays incomplete
        let o = OwnedDir::continue_in(&out, "explore", "--resume").unwrap();
        write(&out.join("screens/s1.png"), "png");
        assert!(o.finish().unwrap().is_empty(), "a resume removes nothing");
        let o = OwnedDir::open(&out, "explore", "--out").unwrap();
        write(&out.join("graph.json"), "{}");
        let removed = o.finish().unwrap();
        assert_eq!(removed.len(), 2, "{removed:?}");
        assert!(
            !out.join("screens").exists(),
            "the emptied folder is removed"
        );
    }

    #[test]
    fn a_manifest_naming_files_outside_the_folder_removes_nothing_there() {
        let d = tempfile::tempdir().unwrap();
        let victim = d.path().join("victim.txt");
        write(&victim, "keep");
        let out = d.path().join("ds");
        std::fs::create_dir_all(&out).unwrap();
        // A link in the folder to a folder outside: its files are never walked.
        std::os::unix::fs::symlink(d.path(), out.join("up")).unwrap();
        let m = Manifest {
            format_version: MANIFEST_VERSION,
            command: "dataset build".into(),
            complete: true,
            files: vec!["../victim.txt".into(), "up/victim.txt".into(), "up".into()],
        };
        write(&out.join(MANIFEST), &serde_json::to_string(&m).unwrap());
        let o = OwnedDir::open(&out, "dataset build", "--out").unwrap();
        let removed = o.finish().unwrap();
        assert_eq!(removed, ["up"], "only the link itself, found in the folder");
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    }
}
