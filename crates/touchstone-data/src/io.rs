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

/// The most bytes Touchstone reads from one input file (a recording, a manifest, a model's
/// weights): 4 GiB, or `TOUCHSTONE_MAX_INPUT_GIB`. A larger file is refused before it is read;
/// so is a decompressed member that would inflate past it.
pub fn max_input_bytes() -> u64 {
    static LIMIT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *LIMIT.get_or_init(|| {
        std::env::var("TOUCHSTONE_MAX_INPUT_GIB")
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|g| g.is_finite() && *g > 0.0)
            .map_or(4 << 30, |g| (g * (1u64 << 30) as f64) as u64)
    })
}

/// The most bytes of a small text file (a manifest, `model.json`, a label list): 64 MiB.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// Opens `path` for reading if it is a regular file (after following symbolic links) of at most
/// `limit` bytes, and returns it with its size. A device (`/dev/zero`), a FIFO (which would block
/// the open until a writer comes), a socket or a folder is refused before it is opened.
pub fn open_regular(path: &Path, limit: u64) -> Result<(std::fs::File, u64)> {
    let meta = std::fs::metadata(path).map_err(|e| DataError::io(path, e))?;
    if !meta.is_file() {
        let kind = kind_of(&meta.file_type());
        return Err(DataError::format(path, format!("is {kind}, not a regular file")));
    }
    if meta.len() > limit {
        return Err(DataError::format(
            path,
            format!("is {} bytes, above the {limit}-byte limit for this file (TOUCHSTONE_MAX_INPUT_GIB raises the limit for recordings)", meta.len()),
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    Ok((file, meta.len()))
}

fn kind_of(t: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

/// Reads a regular file of at most `limit` bytes whole (never more than `limit`, even if it
/// grows while being read).
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let (file, len) = open_regular(path, limit)?;
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(limit + 1).read_to_end(&mut bytes).map_err(|e| DataError::io(path, e))?;
    if bytes.len() as u64 > limit {
        return Err(DataError::format(path, format!("grew past the {limit}-byte limit while being read")));
    }
    Ok(bytes)
}

/// A regular text file of at most [`max_input_bytes`], as UTF-8.
pub fn read_to_string(path: &Path) -> Result<String> {
    read_text(path, max_input_bytes())
}

/// A regular text file of at most `limit` bytes, as UTF-8.
pub fn read_text(path: &Path, limit: u64) -> Result<String> {
    String::from_utf8(read_bounded(path, limit)?)
        .map_err(|e| DataError::format(path, format!("not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to())))
}

/// The bytes this process can still allocate before the system refuses (or kills it): the
/// least of the address-space limit (`ulimit -v`) less what is mapped, the control group's memory
/// limit less its use, and the memory the kernel reports available. `None` when none is known.
pub fn memory_headroom() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let field_kib = |text: &str, key: &str| -> Option<u64> {
        text.lines().find_map(|l| l.strip_prefix(key))?.trim().trim_end_matches("kB").trim().parse::<u64>().ok().map(|k| k * 1024)
    };
    let mut room: Vec<u64> = Vec::new();
    if let Some(meminfo) = read("/proc/meminfo") {
        room.extend(field_kib(&meminfo, "MemAvailable:"));
    }
    if let (Some(max), Some(cur)) = (read("/sys/fs/cgroup/memory.max"), read("/sys/fs/cgroup/memory.current")) {
        if let (Ok(max), Ok(cur)) = (max.trim().parse::<u64>(), cur.trim().parse::<u64>()) {
            room.push(max.saturating_sub(cur));
        }
    }
    if let (Some(limits), Some(status)) = (read("/proc/self/limits"), read("/proc/self/status")) {
        let soft =
            limits.lines().find(|l| l.starts_with("Max address space")).and_then(|l| l.split_whitespace().nth(3)).and_then(|v| v.parse::<u64>().ok());
        if let (Some(soft), Some(mapped)) = (soft, field_kib(&status, "VmSize:")) {
            room.push(soft.saturating_sub(mapped));
        }
    }
    room.into_iter().min()
}

/// Refuses, before allocating it, `bytes` of memory for `what` that this process cannot have
/// ([`memory_headroom`]): an allocation failure aborts the process, which no error can report.
pub fn check_allocation(path: &Path, bytes: u64, what: &str) -> Result<()> {
    match memory_headroom() {
        Some(room) if bytes > room => Err(DataError::format(
            path,
            format!("{what} needs {:.2} GiB of memory, but only {:.2} GiB can be allocated here", bytes as f64 / GIB, room as f64 / GIB),
        )),
        _ => Ok(()),
    }
}

const GIB: f64 = (1u64 << 30) as f64;

/// At most `max` characters of `text` for an error message, with control characters escaped and
/// an ellipsis where it was cut: an error quotes what it found, never a whole file.
pub fn excerpt(text: &str, max: usize) -> String {
    let mut out = String::new();
    for (i, c) in text.chars().enumerate() {
        if i == max {
            out.push('…');
            break;
        }
        out.extend(c.escape_debug());
    }
    out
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
    /// A crash point read from the environment variable `var`.
    pub const fn new(var: &'static str) -> CrashHook {
        CrashHook { var, step: std::sync::atomic::AtomicUsize::new(0), at: std::sync::OnceLock::new() }
    }

    /// Counts one call; aborts the process at the N-th when the variable asks for it.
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
/// Inside a stage: the SHA-256 and path of every file it holds (`sha256sum`'s format), written
/// last before the commit point. A stage whose files do not match it is not one of ours, or
/// was damaged, and is set aside instead of being moved over a good folder.
pub const STAGE_LIST: &str = ".commit.sha256";
/// Where a damaged stage is set aside (its files kept for a person to look at).
pub const STAGE_REJECTED: &str = ".commit.rejected";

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
    write_stage_list(&stage)?;
    sync_tree(&stage)?;
    COMMIT_CRASH.point();
    let ready = dir.join(STAGE_READY);
    std::fs::rename(&stage, &ready).map_err(|e| DataError::io(&ready, e))?;
    sync_dir(dir)?;
    COMMIT_CRASH.point();
    roll_forward(dir, &ready)?;
    Ok(())
}

/// The SHA-256 of bytes as lowercase hex: a model's `weights_sha256` and a commit stage's list.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex(&sha2::Sha256::digest(bytes))
}

fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// [`sha256_hex`] of a regular file, streamed.
fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    let (mut f, _) = open_regular(path, max_input_bytes())?;
    let mut h = sha2::Sha256::new();
    std::io::copy(&mut f, &mut h).map_err(|e| DataError::io(path, e))?;
    Ok(hex(&h.finalize()))
}

/// Writes [`STAGE_LIST`] for the files of `stage`.
fn write_stage_list(stage: &Path) -> Result<()> {
    let mut list = String::new();
    for rel in files_under(stage, usize::MAX)? {
        list += &format!("{}  {}\n", sha256_file(&stage.join(&rel))?, rel.display());
    }
    write_atomic(&stage.join(STAGE_LIST), list.as_bytes())
}

/// Why the committed stage `ready` of `dir` is not whole, or `None` if it is: every file its
/// [`STAGE_LIST`] names is in the stage with that hash, or already moved into `dir` with it (a
/// roll-forward that a crash interrupted), and the stage holds nothing else.
fn stage_fault(dir: &Path, ready: &Path) -> Result<Option<String>> {
    let list_path = ready.join(STAGE_LIST);
    let Ok((file, _)) = open_regular(&list_path, MAX_TEXT_BYTES) else {
        return Ok(Some(format!("it has no readable {STAGE_LIST}")));
    };
    let mut text = String::new();
    if std::io::Read::read_to_string(&mut std::io::BufReader::new(file), &mut text).is_err() {
        return Ok(Some(format!("its {STAGE_LIST} is not text")));
    }
    let mut listed = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let Some((hash, rel)) = line.split_once("  ") else {
            return Ok(Some(format!("{STAGE_LIST} line {} is not `SHA256  PATH`", n + 1)));
        };
        let rel = std::path::PathBuf::from(rel);
        if rel.components().any(|c| !matches!(c, std::path::Component::Normal(_))) {
            return Ok(Some(format!("{STAGE_LIST} line {} names a path outside the folder", n + 1)));
        }
        // In the stage, or already moved into the folder (a writer may move it meanwhile). A
        // file that cannot be read as a regular file (a FIFO, a folder) does not match.
        let not_found = |r: &Result<String>| matches!(r, Err(DataError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound);
        let mut digest = sha256_file(&ready.join(&rel));
        if not_found(&digest) {
            digest = sha256_file(&dir.join(&rel));
        }
        if digest.ok().as_deref() != Some(hash) {
            return Ok(Some(format!("{} does not match its checksum", rel.display())));
        }
        listed.push(rel);
    }
    if let Some(extra) = files_under(ready, usize::MAX)?.into_iter().find(|f| f.as_os_str() != STAGE_LIST && !listed.contains(f)) {
        return Ok(Some(format!("it holds {}, which its {STAGE_LIST} does not list", extra.display())));
    }
    Ok(None)
}

/// Sets a damaged stage aside as [`STAGE_REJECTED`] (replacing an older one), with a note.
fn set_aside(dir: &Path, ready: &Path, why: &str) -> Result<()> {
    let rejected = dir.join(STAGE_REJECTED);
    if rejected.exists() {
        std::fs::remove_dir_all(&rejected).map_err(|e| DataError::io(&rejected, e))?;
    }
    std::fs::rename(ready, &rejected).map_err(|e| DataError::io(&rejected, e))?;
    crate::note!("{}: a pending commit was not whole ({why}): set aside as {STAGE_REJECTED}, the committed files kept", dir.display());
    Ok(())
}

/// Flushes a folder's entries (the renames into it) to disk.
fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir).and_then(|f| f.sync_all()).map_err(|e| DataError::io(dir, e))
}

/// A folder as a reader sees it: its committed files, which are those of a whole pending stage
/// where one is being moved into place, otherwise the folder's own.
pub struct Committed {
    dir: std::path::PathBuf,
    stage: Option<std::path::PathBuf>,
}

impl Committed {
    /// Where the committed version of `name` is now. While a writer moves a stage into place a
    /// file is in the stage until its rename, and in the folder after: [`Committed::read`] looks
    /// in that order, so it never takes an older file than the commit's.
    pub fn path(&self, name: &str) -> std::path::PathBuf {
        match &self.stage {
            Some(s) if s.join(name).exists() => s.join(name),
            _ => self.dir.join(name),
        }
    }

    /// The committed `name`, at most `limit` bytes.
    pub fn read(&self, name: &str, limit: u64) -> Result<Vec<u8>> {
        if let Some(s) = &self.stage {
            match read_bounded(&s.join(name), limit) {
                Err(DataError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {}
                other => return other,
            }
        }
        read_bounded(&self.dir.join(name), limit)
    }
}

/// The lock file of a folder Touchstone writes into (held exclusively by its writer).
pub const LOCK_FILE: &str = ".touchstone.lock";

/// For readers of a folder (a model load): completes a committed but unfinished
/// [`commit_folder`] so the files read are the new ones, all of them. Only when the folder's
/// writer lock is free: while a writer holds it, reading would race its commit, so that is an
/// error. A folder with no pending commit is not touched (read-only folders load as before).
///
/// A stage that is not whole (its files do not match its [`STAGE_LIST`]) is set aside, never
/// moved over the folder. While a writer holds the lock, the reader is given the committed state
/// without touching the folder: the stage's files if it is whole, else the folder's own.
pub fn finish_pending_commit(dir: &Path) -> Result<Committed> {
    let ready = dir.join(STAGE_READY);
    let own = Committed { dir: dir.to_path_buf(), stage: None };
    if !ready.is_dir() {
        return Ok(own);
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
            // The writer is moving its stage into place: read through it if it is whole.
            let whole = stage_fault(dir, &ready)?.is_none();
            return Ok(Committed { stage: whole.then_some(ready), ..own });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(DataError::io(&lock_path, e)),
    }
    finish_stage(dir, &ready)?;
    Ok(own)
}

/// Moves a whole stage into place, or sets a damaged one aside.
fn finish_stage(dir: &Path, ready: &Path) -> Result<()> {
    match stage_fault(dir, ready)? {
        None => roll_forward(dir, ready),
        Some(why) => set_aside(dir, ready, &why),
    }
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
        finish_stage(dir, &ready)?;
    }
    Ok(())
}

/// Moves every file under `ready` to the same place under `dir`, then removes `ready`. Each move
/// is a rename, so repeating it after a crash finishes what is left.
fn roll_forward(dir: &Path, ready: &Path) -> Result<()> {
    for rel in files_under(ready, usize::MAX)?.into_iter().filter(|f| f.as_os_str() != STAGE_LIST) {
        let (from, to) = (ready.join(&rel), dir.join(&rel));
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        }
        std::fs::rename(&from, &to).map_err(|e| DataError::io(&to, e))?;
        COMMIT_CRASH.point();
    }
    std::fs::remove_dir_all(ready).map_err(|e| DataError::io(ready, e))?;
    sync_dir(dir)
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
