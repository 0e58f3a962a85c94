//! Atomic file writes: a crash mid-write never leaves a half-written model or report.

use crate::error::{DataError, Result};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file in the same directory, then renames it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    let tmp = temp_path(path);
    let mut f = std::fs::File::create(&tmp).map_err(|e| DataError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| DataError::io(&tmp, e))?;
    f.sync_all().map_err(|e| DataError::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// The temporary sibling used by [`write_atomic`] and by writers that produce the file
/// themselves (burn's `save_file`, plotters) before renaming it into place.
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Runs `write` on a temporary sibling path, then renames it to `path`.
pub fn with_temp_then_rename<E>(path: &Path, write: impl FnOnce(&Path) -> std::result::Result<(), E>) -> std::result::Result<(), E>
where
    E: From<DataError>,
{
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    }
    let tmp = temp_path(path);
    write(&tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))?;
    Ok(())
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json_atomic<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut s = serde_json::to_string_pretty(value).map_err(|e| DataError::invalid(format!("cannot serialise {}: {e}", path.display())))?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
}

pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// A test hook for kill tests: aborts the process (as `kill -9` would, with no cleanup) at the
/// N-th call of [`CrashHook::point`] over the run, N read from the environment variable `var`.
/// Unset (always, outside those tests) it does nothing.
pub struct CrashHook {
    var: &'static str,
    step: std::sync::atomic::AtomicUsize,
    at: std::sync::OnceLock<Option<usize>>,
}

impl CrashHook {
    pub const fn new(var: &'static str) -> CrashHook {
        CrashHook { var, step: std::sync::atomic::AtomicUsize::new(0), at: std::sync::OnceLock::new() }
    }

    pub fn point(&self) {
        let at = *self.at.get_or_init(|| std::env::var(self.var).ok().and_then(|v| v.parse().ok()));
        if let Some(at) = at {
            if self.step.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1 == at {
                std::process::abort();
            }
        }
    }
}

/// `TOUCHSTONE_ABORT_AT_COMMIT_STEP=N`: the folder kill test's crash points in [`commit_folder`].
static COMMIT_CRASH: CrashHook = CrashHook::new("TOUCHSTONE_ABORT_AT_COMMIT_STEP");

/// A folder's files being staged for one commit (removed if found: it never committed).
pub const STAGE_WRITING: &str = ".commit.writing";
/// A complete stage: committed, its files still to move into place (done by [`recover_folder`]).
pub const STAGE_READY: &str = ".commit.ready";

/// Writes a set of files into `dir` as one commit: `write` puts them into a staging folder, whose
/// rename to [`STAGE_READY`] is the commit point; the files are then moved into `dir`, replacing
/// their old versions. A crash before the rename leaves `dir` as it was (the stage is removed on
/// the next recovery); a crash after it is completed by the next [`recover_folder`], which every
/// writer and every model load runs first. So a model's weights, manifest and report are never
/// seen mixed with another run's, and the old ones are not lost before the new ones are whole.
pub fn commit_folder<E: From<DataError>>(dir: &Path, write: impl FnOnce(&Path) -> std::result::Result<(), E>) -> std::result::Result<(), E> {
    recover_folder(dir)?;
    let stage = dir.join(STAGE_WRITING);
    std::fs::create_dir_all(&stage).map_err(|e| DataError::io(&stage, e))?;
    write(&stage)?;
    sync_tree(&stage)?;
    COMMIT_CRASH.point();
    let ready = dir.join(STAGE_READY);
    std::fs::rename(&stage, &ready).map_err(|e| DataError::io(&ready, e))?;
    COMMIT_CRASH.point();
    roll_forward(dir, &ready)?;
    Ok(())
}

/// The lock file of a folder Touchstone writes into (held exclusively by its writer).
pub const LOCK_FILE: &str = ".touchstone.lock";

/// For readers of a folder (a model load): completes a committed but unfinished
/// [`commit_folder`] so the files read are the new ones, all of them. Only when the folder's
/// writer lock is free: while a writer holds it, reading would race its commit, so that is an
/// error. A folder with no pending commit is not touched (read-only folders load as before).
pub fn finish_pending_commit(dir: &Path) -> Result<()> {
    let ready = dir.join(STAGE_READY);
    if !ready.is_dir() {
        return Ok(());
    }
    let lock_path = dir.join(LOCK_FILE);
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| DataError::format(dir, format!("an interrupted write is pending here ({STAGE_READY}) and cannot be completed: {e}")))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(DataError::format(dir, "a touchstone run is writing this folder right now: try again when it has finished"));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(DataError::io(&lock_path, e)),
    }
    roll_forward(dir, &ready)
}

/// For the writer that holds the folder's lock: finishes or discards an interrupted
/// [`commit_folder`] in `dir` (a complete stage is moved into place, an incomplete one removed).
pub fn recover_folder(dir: &Path) -> Result<()> {
    let stage = dir.join(STAGE_WRITING);
    if stage.exists() {
        std::fs::remove_dir_all(&stage).map_err(|e| DataError::io(&stage, e))?;
    }
    let ready = dir.join(STAGE_READY);
    if ready.is_dir() {
        roll_forward(dir, &ready)?;
    }
    Ok(())
}

/// Moves every file under `ready` to the same place under `dir`, then removes `ready`. Each move
/// is a rename, so repeating it after a crash finishes what is left.
fn roll_forward(dir: &Path, ready: &Path) -> Result<()> {
    for rel in files_under(ready, usize::MAX)? {
        let (from, to) = (ready.join(&rel), dir.join(&rel));
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        }
        std::fs::rename(&from, &to).map_err(|e| DataError::io(&to, e))?;
        COMMIT_CRASH.point();
    }
    std::fs::remove_dir_all(ready).map_err(|e| DataError::io(ready, e))
}

/// Paths of the files under `root` (down to `max_depth` folders), relative to it, sorted (so a
/// commit moves them in one order).
fn files_under(root: &Path, max_depth: usize) -> Result<Vec<std::path::PathBuf>> {
    let mut out = Vec::new();
    let mut todo = vec![(std::path::PathBuf::new(), 0)];
    while let Some((rel, depth)) = todo.pop() {
        let here = root.join(&rel);
        for entry in std::fs::read_dir(&here).map_err(|e| DataError::io(&here, e))? {
            let entry = entry.map_err(|e| DataError::io(&here, e))?;
            let (name, kind) = (entry.file_name(), entry.file_type().map_err(|e| DataError::io(entry.path(), e))?);
            if kind.is_dir() {
                if depth < max_depth {
                    todo.push((rel.join(&name), depth + 1));
                }
            } else {
                out.push(rel.join(&name));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Flushes every file under `root` to disk before the commit point.
fn sync_tree(root: &Path) -> Result<()> {
    for rel in files_under(root, usize::MAX)? {
        let p = root.join(rel);
        std::fs::File::open(&p).and_then(|f| f.sync_all()).map_err(|e| DataError::io(&p, e))?;
    }
    Ok(())
}

/// Removes the temporary siblings ([`temp_path`]) that a killed writer left in `dir` and its
/// sub-folders two levels down (`fold-K/`, `fold-K/checkpoint/`): `.NAME.PID.tmp` of a process
/// other than this one. Run by a writer that holds the folder's lock, so no live writer owns them.
pub fn remove_stale_temps(dir: &Path) -> Result<usize> {
    let own = format!(".{}.tmp", std::process::id());
    let mut removed = 0;
    for rel in files_under(dir, 2)? {
        let name = rel.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let stale = name.starts_with('.')
            && !name.ends_with(&own)
            && name
                .strip_suffix(".tmp")
                .and_then(|s| s.rsplit_once('.'))
                .is_some_and(|(stem, pid)| stem.len() > 1 && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
        if stale {
            let p = dir.join(&rel);
            std::fs::remove_file(&p).map_err(|e| DataError::io(&p, e))?;
            removed += 1;
        }
    }
    Ok(removed)
}

thread_local! {
    static IN_FOREIGN_PARSER: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs a third-party parser that can panic on malformed input (a bug in that crate: the fuzz
/// suite found `mcap` 0.26 slicing past a chunk's end), turning the panic into `Err(message)`.
/// While it runs, [`in_foreign_parser`] is true, so a front door's panic hook can stay quiet
/// about a panic that becomes an ordinary error.
pub fn catch_foreign_panic<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    IN_FOREIGN_PARSER.with(|g| g.set(true));
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    IN_FOREIGN_PARSER.with(|g| g.set(false));
    out.map_err(|p| p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default())
}

/// True inside [`catch_foreign_panic`] on this thread.
pub fn in_foreign_parser() -> bool {
    IN_FOREIGN_PARSER.with(|g| g.get())
}
