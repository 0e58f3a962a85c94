//! What every target shares: a fuzz input holds several files separated by a marker line, each
//! target writes them where its loader looks, loads, and lets any `Err` pass (a clean error is
//! the right answer to a bad file); a panic, abort, hang or unbounded allocation is the bug.
#![allow(dead_code)]

use std::path::PathBuf;

/// The line between two files of one input (`fuzz/seeds.sh` writes seeds in this shape).
pub const SEPARATOR: &[u8] = b"\n%%touchstone-fuzz-file%%\n";

/// Splits `data` at the separators into exactly `n` parts (missing ones are empty; the last
/// part keeps any further separators).
pub fn parts(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut out = Vec::with_capacity(n);
    let mut rest = data;
    while out.len() + 1 < n {
        match rest.windows(SEPARATOR.len()).position(|w| w == SEPARATOR) {
            Some(i) => {
                out.push(&rest[..i]);
                rest = &rest[i + SEPARATOR.len()..];
            }
            None => break,
        }
    }
    out.push(rest);
    while out.len() < n {
        out.push(&[]);
    }
    out
}

/// A fresh scratch folder for this process (on tmpfs where there is one), emptied per input.
pub fn scratch() -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
    let dir = base.join(format!("touchstone-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

/// Writes `bytes` to `dir/rel`, creating folders.
pub fn put(dir: &std::path::Path, rel: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).expect("scratch sub-folder");
    std::fs::write(&p, bytes).expect("scratch file");
    p
}

/// The spec's query from the input's last part (options are fuzzed too): one line, no NULs.
pub fn query(part: &[u8]) -> String {
    let q = String::from_utf8_lossy(part);
    let q = q.lines().next().unwrap_or("").trim();
    if q.is_empty() {
        String::new()
    } else {
        format!("?{q}")
    }
}

/// Loads a spec. An `Err` is a fine answer (the mutation test, `tests/mutants.rs` in
/// touchstone-eval, checks what errors say); only its message is built, to exercise `Display`.
pub fn load(spec: &str) {
    quiet_inside_foreign_parsers();
    if let Err(e) = touchstone_data::load(spec) {
        assert!(!e.to_string().is_empty());
    }
}

/// libFuzzer's panic hook aborts on every panic, but a panic inside a third-party parser that
/// `touchstone_data::io::catch_foreign_panic` wraps becomes an ordinary error for the user (the
/// CLI's hook stays quiet there too): let it unwind to that guard, and abort on any other.
fn quiet_inside_foreign_parsers() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let abort_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !touchstone_data::io::in_foreign_parser() {
                abort_hook(info);
            }
        }));
    });
}
