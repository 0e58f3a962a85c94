//! Deterministic mutants of real files for the mutation tests (loaders here, `predict` in
//! touchstone-eval's `tests/mutants.rs`, which includes this file): the damage a disk, a cable,
//! an editor or a hand-written converter does to a recording, chosen by a seeded generator so
//! that every run tries the same mutants and a failure names the one to reproduce.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::mpsc;
use std::time::Duration;

/// Text a damaged or hand-made file plausibly holds where a value belongs.
const TOKENS: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "-1",
    "0",
    "-0",
    "99999999999999999999",
    "4294967296",
    "18446744073709551616",
    ",",
    ",,",
    "\n",
    "\r\n",
    "\"",
    "\u{feff}",
    ":",
    "::",
    "?",
    " ",
    "\t",
    "@data\n",
    "#",
    "true",
    "[]",
    "{}",
    "é",
    "\0",
];
const BYTES: &[u8] = &[0, 0xff, 0x7f, 0x80, b'-', b'9', b',', b'\n', b':', b'.', b'e', b' ', b'"', b'?'];

pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    pub fn new(seed: u64) -> Mutator {
        Mutator { rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    pub fn below(&mut self, n: usize) -> usize {
        self.rng.random_range(0..n.max(1))
    }

    /// One mutant of `src` and a description of what was done to it.
    pub fn mutate(&mut self, src: &[u8]) -> (String, Vec<u8>) {
        let mut b = src.to_vec();
        let n = b.len().max(1);
        let at = self.below(n).min(b.len());
        let what = match self.below(11) {
            0 => {
                let bit = self.below(8);
                if at < b.len() {
                    b[at] ^= 1 << bit;
                }
                format!("bit {bit} of byte {at} flipped")
            }
            1 => {
                let v = BYTES[self.below(BYTES.len())];
                if at < b.len() {
                    b[at] = v;
                }
                format!("byte {at} set to {v:#04x}")
            }
            2 => {
                let len = 1 + self.below(64);
                let end = (at + len).min(b.len());
                b.drain(at..end);
                format!("bytes {at}..{end} deleted")
            }
            3 => {
                let len = 1 + self.below(256);
                let end = (at + len).min(b.len());
                let copy = b[at..end].to_vec();
                b.splice(end..end, copy);
                format!("bytes {at}..{end} duplicated")
            }
            4 => {
                b.truncate(at);
                format!("truncated to {at} bytes")
            }
            5 => {
                let t = TOKENS[self.below(TOKENS.len())];
                b.splice(at..at, t.bytes());
                format!("{t:?} inserted at byte {at}")
            }
            6 => {
                // A number (a run of digits, signs, dots and exponents) replaced by a token.
                let t = TOKENS[self.below(TOKENS.len())];
                let start = (at..b.len()).find(|&i| b[i].is_ascii_digit()).unwrap_or(at);
                let end = (start..b.len()).find(|&i| !(b[i].is_ascii_digit() || b"+-.eE".contains(&b[i]))).unwrap_or(b.len());
                b.splice(start..end, t.bytes());
                format!("the number at byte {start} replaced by {t:?}")
            }
            7 | 8 => {
                // Whole lines: one swapped with another, duplicated or deleted.
                let mut lines: Vec<Vec<u8>> = b.split(|&c| c == b'\n').map(|l| l.to_vec()).collect();
                let (i, j) = (self.below(lines.len()), self.below(lines.len()));
                let what = match self.below(3) {
                    0 => {
                        lines.swap(i, j);
                        format!("lines {} and {} swapped", i + 1, j + 1)
                    }
                    1 => {
                        let l = lines[i].clone();
                        lines.insert(j, l);
                        format!("line {} copied before line {}", i + 1, j + 1)
                    }
                    _ => {
                        lines.remove(i);
                        format!("line {} deleted", i + 1)
                    }
                };
                b = lines.join(&b'\n');
                what
            }
            9 => {
                // A length or count field of a binary format: four bytes set to an extreme.
                let v: u32 = [0, 1, 0x7fff_ffff, 0xffff_ffff, 1 << 30, 0x8000_0000][self.below(6)];
                let end = (at + 4).min(b.len());
                let bytes = v.to_le_bytes();
                b[at..end].copy_from_slice(&bytes[..end - at]);
                format!("bytes {at}..{end} set to {v:#x} (little-endian)")
            }
            _ => {
                // Several small hits at once.
                let mut parts = Vec::new();
                for _ in 0..3 {
                    let (what, next) = self.mutate(&b);
                    b = next;
                    parts.push(what);
                }
                parts.join("; ")
            }
        };
        (what, b)
    }
}

/// Runs `f` on its own thread and returns its result; a panic or a run longer than `limit` is a
/// test failure naming `what`.
pub fn guarded<T: Send + 'static>(what: &str, limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let out = f();
        let _ = tx.send(());
        out
    });
    match rx.recv_timeout(limit) {
        Ok(()) => handle.join().unwrap_or_else(|_| panic!("{what}: panicked")),
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("{what}: panicked"),
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("{what}: still running after {limit:?} (a hang)"),
    }
}
