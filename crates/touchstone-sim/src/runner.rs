//! Runs episodes in parallel, one MuJoCo model + data per episode on each worker thread.

use crate::{Divergence, Result, SimError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Draws of one episode before the generator gives up (a model that diverges this often is broken).
pub const MAX_ATTEMPTS: usize = 20;

/// How a generator run went (stored in the manifest, printed by the CLI).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunStats {
    /// Episodes generated.
    pub episodes: usize,
    /// Draws thrown away because the simulation diverged (then re-drawn).
    pub redrawn: usize,
    /// Worker threads.
    pub threads: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Throughput.
    pub episodes_per_s: f64,
}

/// The RNG of one draw: a function of the dataset seed, the episode index and the attempt only.
pub fn episode_rng(seed: u64, index: usize, attempt: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((index as u64) << 8) | attempt as u64);
    rng
}

/// Runs `episode(rng, index)` for `0..n` on `threads` workers; a draw that returns `Err(Divergence)`
/// is re-drawn with the next attempt's RNG. Results come back in index order. `progress(done)` is
/// called after each finished episode.
pub fn run_episodes<T, F>(n: usize, seed: u64, threads: usize, progress: &(dyn Fn(usize) + Sync), episode: F) -> Result<(Vec<T>, RunStats)>
where
    T: Send,
    F: Fn(&mut ChaCha8Rng, usize) -> Result<std::result::Result<T, Divergence>> + Sync,
{
    let threads = threads.clamp(1, n.max(1));
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let redrawn = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<T>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let failure: Mutex<Option<SimError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n || failure.lock().unwrap().is_some() {
                    break;
                }
                let mut last = String::new();
                let mut result = None;
                for attempt in 0..MAX_ATTEMPTS {
                    let mut rng = episode_rng(seed, i, attempt);
                    match episode(&mut rng, i) {
                        Ok(Ok(v)) => {
                            result = Some(v);
                            break;
                        }
                        Ok(Err(Divergence(why))) => {
                            redrawn.fetch_add(1, Ordering::Relaxed);
                            last = why;
                        }
                        Err(e) => {
                            *failure.lock().unwrap() = Some(e);
                            return;
                        }
                    }
                }
                match result {
                    Some(v) => *slots[i].lock().unwrap() = Some(v),
                    None => {
                        *failure.lock().unwrap() = Some(SimError::Diverged { index: i, attempts: MAX_ATTEMPTS, last });
                        return;
                    }
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap() {
        return Err(e);
    }
    let out: Vec<T> = slots.into_iter().map(|m| m.into_inner().unwrap().expect("every slot filled")).collect();
    let seconds = start.elapsed().as_secs_f64();
    let stats = RunStats { episodes: n, redrawn: redrawn.into_inner(), threads, seconds, episodes_per_s: n as f64 / seconds.max(1e-9) };
    Ok((out, stats))
}
