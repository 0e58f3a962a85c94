//! Live topics onto one clock, exactly as the offline loader puts a bag's topics onto it: the
//! first topic's messages are the rows; every other topic is linearly interpolated at each clock
//! stamp (`resample=linear`, the default: `formats::resample_linear`) or held at its latest
//! message before it (`resample=hold`: `formats::resample_hold`); held at its first value
//! for clock rows up to one of its intervals before its first message and at its last value up
//! to one interval after its last (`windows::covered_rows`), and clock rows outside that are
//! dropped. Offline, the whole recording is at hand. Live, under `linear` a clock row waits until
//! every other topic has a message at or after its stamp — up to one interval of the slowest
//! topic — and under `hold` it goes at once; either way a live row equals the offline row of the
//! same messages (to the rounding of the interpolation weight, which offline is computed from f32
//! seconds since the bag's first message and here from i64 nanoseconds).

use std::collections::VecDeque;

/// One clock message: its header stamp, when it arrived (wall clock), and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct ClockRow {
    /// Header stamp, ns since the epoch.
    pub stamp_ns: i64,
    /// When the node took it from the topic, wall clock ns.
    pub received_ns: i64,
    /// The clock topic's channels.
    pub values: Vec<f32>,
}

/// A row of every input's channels on the clock (clock channels first, then each other topic's).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The clock message's header stamp, ns since the epoch.
    pub stamp_ns: i64,
    /// When the clock message arrived, wall clock ns.
    pub received_ns: i64,
    /// Every topic's channels.
    pub values: Vec<f32>,
    /// Clock rows were dropped just before this one (not covered, or the resampler started
    /// over): no window may span them.
    pub after_gap: bool,
}

/// The recent messages of one non-clock topic.
#[derive(Debug, Default)]
struct Other {
    width: usize,
    times: VecDeque<i64>,
    values: VecDeque<Vec<f32>>,
    /// Its first message's stamp and the interval after it (the hold before its first message).
    first: Option<i64>,
    first_dt: Option<i64>,
    /// Silent: pending rows past its last message's hold are dropped, not waited for.
    stale: bool,
    /// `resample=hold`: the latest message before a row, not an interpolation.
    hold: bool,
}

impl Other {
    fn last(&self) -> Option<i64> {
        self.times.back().copied()
    }

    /// The hold after its last message: its latest interval.
    fn last_dt(&self) -> i64 {
        let n = self.times.len();
        if n >= 2 {
            self.times[n - 1] - self.times[n - 2]
        } else {
            self.first_dt.unwrap_or(0)
        }
    }

    /// Its value at clock stamp `t`, when it can be told now: `Some(Some(v))` a value,
    /// `Some(None)` not covered (drop the row), `None` wait for more messages.
    fn at(&self, t: i64) -> Option<Option<Vec<f32>>> {
        let (first, first_dt) = (self.first?, self.first_dt);
        if t <= first {
            // Before (or at) its first message: held at the first value within one interval.
            let dt = first_dt?;
            return Some((t >= first - dt).then(|| self.values[0].clone()));
        }
        let last = self.last()?;
        if t > last {
            let held = t <= last + self.last_dt();
            // Held: under `hold` the latest message is the value now; under `linear` only once
            // the topic has gone silent (the last message's hold, as offline at a recording's end).
            if self.hold && held {
                return Some(self.values.back().cloned());
            }
            if !self.stale {
                return None;
            }
            return Some(held.then(|| self.values.back().cloned().unwrap_or_default()));
        }
        if self.hold {
            // The latest message strictly before t (t > first here).
            return Some(Some(self.values[self.times.partition_point(|&x| x < t) - 1].clone()));
        }
        // times[j] <= t < times[j + 1], or t == the last time.
        let j = self.times.partition_point(|&x| x <= t) - 1;
        if j + 1 >= self.times.len() {
            return Some(Some(self.values[j].clone()));
        }
        let (t0, t1) = (self.times[j], self.times[j + 1]);
        let w = if t1 > t0 { ((t - t0) as f64 / (t1 - t0) as f64) as f32 } else { 0.0 };
        Some(Some(self.values[j].iter().zip(&self.values[j + 1]).map(|(&a, &b)| a + w * (b - a)).collect()))
    }

    /// Forgets the messages no row after `t` needs (all but the last one before it).
    fn forget_before(&mut self, t: i64) {
        while self.times.len() >= 2 && self.times[1] < t {
            self.times.pop_front();
            self.values.pop_front();
        }
    }
}

/// Why a message was not used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refused {
    /// Its stamp does not increase on its topic.
    NotIncreasing {
        /// The stamp.
        stamp_ns: i64,
        /// The topic's previous stamp.
        previous_ns: i64,
    },
    /// Its values are not the topic's width.
    Width {
        /// Values given.
        got: usize,
        /// Values expected.
        want: usize,
    },
}

/// The clock topic's rows waiting for the other topics, and those topics' recent messages.
#[derive(Debug)]
pub struct Resampler {
    clock_width: usize,
    last_clock: Option<i64>,
    others: Vec<Other>,
    pending: VecDeque<ClockRow>,
    /// Clock rows dropped as not covered by another topic.
    pub dropped_rows: usize,
    /// A row was dropped since the last one given out.
    gap: bool,
}

/// The most clock rows held waiting for a lagging topic (at 1 kHz, 10 s); older ones are dropped.
const MAX_PENDING: usize = 10_000;

impl Resampler {
    /// A resampler for a clock topic of `clock_width` channels and other topics of these widths
    /// (`hold`: `resample=hold`).
    pub fn new(clock_width: usize, other_widths: &[usize], hold: bool) -> Resampler {
        Resampler {
            clock_width,
            last_clock: None,
            others: other_widths.iter().map(|&width| Other { width, hold, ..Other::default() }).collect(),
            pending: VecDeque::new(),
            dropped_rows: 0,
            gap: false,
        }
    }

    /// A clock message.
    pub fn push_clock(&mut self, row: ClockRow) -> Result<(), Refused> {
        if row.values.len() != self.clock_width {
            return Err(Refused::Width { got: row.values.len(), want: self.clock_width });
        }
        if let Some(prev) = self.last_clock {
            if row.stamp_ns <= prev {
                return Err(Refused::NotIncreasing { stamp_ns: row.stamp_ns, previous_ns: prev });
            }
        }
        self.last_clock = Some(row.stamp_ns);
        self.pending.push_back(row);
        if self.pending.len() > MAX_PENDING {
            self.pending.pop_front();
            self.dropped_rows += 1;
            self.gap = true;
        }
        Ok(())
    }

    /// A message of other topic `k` (0 is the first topic after the clock).
    pub fn push_other(&mut self, k: usize, stamp_ns: i64, values: Vec<f32>) -> Result<(), Refused> {
        let o = &mut self.others[k];
        if values.len() != o.width {
            return Err(Refused::Width { got: values.len(), want: o.width });
        }
        if let Some(prev) = o.last() {
            if stamp_ns <= prev {
                return Err(Refused::NotIncreasing { stamp_ns, previous_ns: prev });
            }
        }
        match (o.first, o.first_dt) {
            (None, _) => o.first = Some(stamp_ns),
            (Some(f), None) => o.first_dt = Some(stamp_ns - f),
            _ => {}
        }
        o.stale = false;
        o.times.push_back(stamp_ns);
        o.values.push_back(values);
        Ok(())
    }

    /// Marks other topic `k` silent (or speaking again): rows past its last message's hold are
    /// then dropped instead of waited for.
    pub fn set_stale(&mut self, k: usize, stale: bool) {
        self.others[k].stale = stale;
    }

    /// Starts over (a new recording: the clock jumped): every buffer is emptied.
    pub fn reset(&mut self) {
        let widths: Vec<usize> = self.others.iter().map(|o| o.width).collect();
        let hold = self.others.first().is_some_and(|o| o.hold);
        let dropped = self.dropped_rows + self.pending.len();
        *self = Resampler::new(self.clock_width, &widths, hold);
        self.dropped_rows = dropped;
        self.gap = true;
    }

    /// The clock rows every other topic now covers, in order, with every topic's channels.
    pub fn ready(&mut self, out: &mut Vec<Row>) {
        while let Some(row) = self.pending.front() {
            let t = row.stamp_ns;
            let mut values = Vec::with_capacity(self.clock_width + self.others.iter().map(|o| o.width).sum::<usize>());
            values.extend_from_slice(&row.values);
            let mut covered = true;
            for o in &self.others {
                match o.at(t) {
                    None => return,
                    Some(None) => covered = false,
                    Some(Some(v)) => values.extend(v),
                }
            }
            let row = self.pending.pop_front().expect("a pending row");
            for o in &mut self.others {
                o.forget_before(t);
            }
            if covered {
                out.push(Row { stamp_ns: row.stamp_ns, received_ns: row.received_ns, values, after_gap: std::mem::take(&mut self.gap) });
            } else {
                self.dropped_rows += 1;
                self.gap = true;
            }
        }
    }

    /// Clock rows waiting.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchstone_data::formats::{resample_hold, resample_linear};

    fn clock(t: i64, v: f32) -> ClockRow {
        ClockRow { stamp_ns: t, received_ns: 0, values: vec![v] }
    }

    /// Rows from messages that arrive interleaved equal the offline resampling of the same
    /// messages, including the holds at both ends and the rows dropped beyond them.
    #[test]
    fn live_rows_equal_the_offline_resampling_of_the_same_messages() {
        for hold in [false, true] {
            live_equals_offline(hold);
        }
    }

    fn live_equals_offline(hold: bool) {
        // A 50 Hz clock from 0 to 2 s and a 15 Hz stream from 0.05 s to 1.9 s.
        let clock_t: Vec<i64> = (0..=100).map(|i| i * 20_000_000).collect();
        let other_t: Vec<i64> = (0..28).map(|i| 50_000_000 + i * 66_666_667).collect();
        let other_v: Vec<f32> = other_t.iter().map(|&t| (t as f32 * 1e-9).sin()).collect();
        let mut r = Resampler::new(1, &[1], hold);
        let mut live = Vec::new();
        let (mut i, mut j) = (0, 0);
        while i < clock_t.len() || j < other_t.len() {
            // Arrival order: by stamp, with the slower stream's messages late by 30 ms.
            if j < other_t.len() && (i >= clock_t.len() || other_t[j] + 30_000_000 <= clock_t[i]) {
                r.push_other(0, other_t[j], vec![other_v[j]]).unwrap();
                j += 1;
            } else {
                r.push_clock(clock(clock_t[i], i as f32)).unwrap();
                i += 1;
            }
            r.ready(&mut live);
        }
        r.set_stale(0, true);
        r.ready(&mut live);
        assert_eq!(r.pending(), 0);
        // Offline: f32 seconds since the first message, rows outside the covered span dropped.
        let s = |t: i64| (t as f64 / 1e9) as f32;
        let (ct, ot): (Vec<f32>, Vec<f32>) = (clock_t.iter().map(|&t| s(t)).collect(), other_t.iter().map(|&t| s(t)).collect());
        let dt = 66_666_667;
        let kept: Vec<usize> = (0..clock_t.len()).filter(|&k| clock_t[k] >= other_t[0] - dt && clock_t[k] <= other_t[27] + dt).collect();
        let resample = if hold { resample_hold } else { resample_linear };
        let offline = resample(&ot, &other_v, 1, &kept.iter().map(|&k| ct[k]).collect::<Vec<_>>());
        assert_eq!(live.len(), kept.len());
        assert_eq!(r.dropped_rows, clock_t.len() - kept.len());
        for ((row, &k), want) in live.iter().zip(&kept).zip(&offline) {
            assert_eq!(row.stamp_ns, clock_t[k]);
            assert_eq!(row.values[0], k as f32);
            assert!((row.values[1] - want).abs() < 1e-5, "hold {hold}, row {k}: live {} offline {want}", row.values[1]);
        }
    }

    #[test]
    fn a_row_waits_for_the_slower_topic_and_bad_messages_are_refused() {
        let mut r = Resampler::new(1, &[2], false);
        let mut out = Vec::new();
        r.push_other(0, 0, vec![0.0, 0.0]).unwrap();
        r.push_other(0, 100, vec![1.0, 10.0]).unwrap();
        r.push_clock(clock(150, 1.0)).unwrap();
        r.ready(&mut out);
        assert!(out.is_empty(), "the other topic has nothing at or after 150 yet");
        r.push_other(0, 200, vec![2.0, 20.0]).unwrap();
        r.ready(&mut out);
        assert_eq!(out[0].values, vec![1.0, 1.5, 15.0]);
        assert_eq!(r.push_clock(clock(150, 0.0)), Err(Refused::NotIncreasing { stamp_ns: 150, previous_ns: 150 }));
        assert_eq!(r.push_other(0, 300, vec![1.0]), Err(Refused::Width { got: 1, want: 2 }));
    }

    /// Under `resample=hold` a row goes out the moment it arrives, with the latest value of the
    /// other topic; under `linear` the same row waits for the next message.
    #[test]
    fn a_held_row_goes_at_once() {
        let mut out = Vec::new();
        let mut r = Resampler::new(1, &[1], true);
        r.push_other(0, 0, vec![0.0]).unwrap();
        r.push_other(0, 100, vec![1.0]).unwrap();
        r.push_clock(ClockRow { stamp_ns: 150, received_ns: 0, values: vec![9.0] }).unwrap();
        r.ready(&mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].values, vec![9.0, 1.0]);
    }
}
