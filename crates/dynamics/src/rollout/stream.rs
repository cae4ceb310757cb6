//! Stored samples by non-temporal (streaming) stores, for outputs far larger than the caches
//! (issue 13: per-trajectory inputs stored at memory speed).
//!
//! An ordinary store to a line that is not in the cache first reads the line (read for
//! ownership), then writes it back: twice the traffic of the data. A streaming store writes a
//! whole 64-byte line without reading it, but only whole, aligned lines are worth streaming
//! (a partial line costs a read as well, or worse, a partial write). A sample is 12 doubles,
//! a line and a half, and each trajectory's samples are contiguous in `(batch, samples, 12)`,
//! so each lane of a task *stages* its samples: the values not yet written, from a line
//! boundary of the output on. Once a stage holds eight rows its whole lines are streamed, twelve
//! consecutive lines of one trajectory, and its partial line moved to the front. The values
//! before a trajectory's first line boundary (shared with the previous trajectory's last line)
//! and those left at the end (or when a trajectory stops) are written by ordinary stores, so a
//! streamed line only ever holds one trajectory's values, written by one lane of one task.
//!
//! Pure data movement: the output holds the same bits, streamed or not. Streaming stores are
//! weakly ordered: a task fences them ([`store_fence`](crate::lanes::store_fence)) before it
//! returns.

use crate::lanes::Shuffle;

/// Doubles in a cache line.
pub(super) const LINE: usize = 8;
/// Values a stage collects before it streams its whole lines: eight rows, twelve lines, so that
/// each lane writes twelve consecutive lines at a time (measured: after every row 0.62-0.65 of
/// the compute-bound rate, per-trajectory inputs stored; after four rows 0.65-0.66; after eight
/// 0.68, `benches/RESULTS.md`).
const FLUSH: usize = 8 * 12;
/// A stage: up to `FLUSH - 1` values and a row of 12, and a line to spare (the partial line
/// moved to the front is read as a whole line).
const STAGE: usize = (FLUSH + 12).div_ceil(LINE) * LINE + LINE;
/// Outputs of at least this many bytes are streamed; smaller ones, which the caller will find
/// in the cache, are written by ordinary stores.
pub(super) const STREAM_BYTES: usize = 16 << 20;

/// The stages of a task's trajectories (empty when its output is not streamed).
#[derive(Debug)]
pub(super) struct Staging {
    /// Per trajectory, its staged values from `at[b].0` on.
    buf: Vec<[f64; STAGE]>,
    /// Per trajectory, the output index of its stage's first value (a line boundary; `usize::MAX`
    /// before its first staged row) and the number of values staged.
    at: Vec<(usize, usize)>,
    /// Output index `i` starts a line when `(lead + i) % LINE == 0`.
    lead: usize,
}

impl Staging {
    /// For the `trajectories` of a task writing `out`, streamed if `stream`.
    pub(super) fn new(trajectories: usize, out: &[f64], stream: bool) -> Self {
        // A slice's doubles are aligned as doubles: a line starts every LINE of them.
        let address = out.as_ptr() as usize;
        let n = if stream { trajectories } else { 0 };
        Self {
            buf: vec![[0.0; STAGE]; n],
            at: vec![(usize::MAX, 0); n],
            lead: (address / std::mem::size_of::<f64>()) % LINE,
        }
    }

    /// Whether the output is streamed.
    #[inline(always)]
    pub(super) fn on(&self) -> bool {
        !self.at.is_empty()
    }

    /// Whether trajectory `b`'s next row (at the end of its stage) can be written straight into
    /// the stage: its first row has been staged.
    #[inline(always)]
    pub(super) fn started(&self, b: usize) -> bool {
        self.at[b].0 != usize::MAX
    }

    /// The stages, for rows written into them in place (at [`Staging::next`]).
    #[inline(always)]
    pub(super) fn buffer(&mut self) -> &mut [f64] {
        self.buf.as_flattened_mut()
    }

    /// Where trajectory `b`'s next row goes in [`Staging::buffer`] (it must have started).
    #[inline(always)]
    pub(super) fn next(&self, b: usize) -> usize {
        b * STAGE + self.at[b].1
    }

    /// Trajectory `b`'s row at output index `at`, the index after its last one: its values up
    /// to its first line boundary by ordinary stores (its first row), the rest staged; then
    /// its whole lines streamed.
    #[inline(always)]
    pub(super) fn push<L: Shuffle>(
        &mut self,
        out: &mut [f64],
        b: usize,
        at: usize,
        row: &[f64; 12],
    ) {
        let mut from = 0;
        if !self.started(b) {
            from = (LINE - (self.lead + at) % LINE) % LINE;
            out[at..at + from].copy_from_slice(&row[..from]);
            self.at[b] = (at + from, 0);
        }
        let (base, len) = self.at[b];
        debug_assert_eq!(base + len, at + from, "rows out of order");
        self.buf[b][len..len + 12 - from].copy_from_slice(&row[from..]);
        self.staged::<L>(out, b, 12 - from);
    }

    /// Trajectory `b` has `count` more values in its stage (written at [`Staging::next`]):
    /// from [`FLUSH`] values on, streams its whole lines and moves its partial line to the
    /// front.
    #[inline(always)]
    pub(super) fn staged<L: Shuffle>(&mut self, out: &mut [f64], b: usize, count: usize) {
        let (base, len) = self.at[b];
        let len = len + count;
        if len < FLUSH {
            self.at[b].1 = len;
            return;
        }
        let stage = &mut self.buf[b];
        let full = len / LINE;
        let lines = &mut out[base..base + full * LINE];
        for (j, dst) in lines.chunks_exact_mut(LINE).enumerate() {
            let src: &[f64; LINE] = stage[j * LINE..(j + 1) * LINE].try_into().expect("a line");
            L::stream_line(src, dst.try_into().expect("a line"));
        }
        let tail: [f64; LINE] = stage[full * LINE..(full + 1) * LINE]
            .try_into()
            .expect("a line");
        stage[..LINE].copy_from_slice(&tail);
        self.at[b] = (base + full * LINE, len - full * LINE);
    }

    /// Writes trajectory `b`'s staged values by ordinary stores (it has stopped, or its task
    /// ends); later rows start a new stage.
    pub(super) fn finish(&mut self, out: &mut [f64], b: usize) {
        if self.on() && self.started(b) {
            let (base, len) = self.at[b];
            out[base..base + len].copy_from_slice(&self.buf[b][..len]);
            self.at[b] = (usize::MAX, 0);
        }
    }

    /// Writes every trajectory's staged values and fences the streaming stores: the task's
    /// output is complete and ordered before any other thread reads it.
    pub(super) fn finish_all(&mut self, out: &mut [f64]) {
        if self.on() {
            for b in 0..self.at.len() {
                self.finish(out, b);
            }
            crate::lanes::store_fence();
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::lanes::{F64x4, F64x8, Lane};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Staged rows land where ordinary stores put them, bit for bit, with the real streaming
    /// stores: every start of the output within a cache line, trajectories of odd and even
    /// lengths (so that their rows start at either half of a line), some stopping part way
    /// (staged values written, then NaN as `TaskOutput::stop` does), rows pushed one at a time
    /// and written in place into the stages.
    fn stages_write_what_stores_write<L: Shuffle>() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for lead in 0..LINE {
            let trajectories = 9;
            let samples: Vec<usize> = (0..trajectories).map(|_| rng.random_range(1..40)).collect();
            let per = 12 * samples.iter().max().unwrap();
            let mut want = vec![0.0; lead + trajectories * per];
            let mut got = want.clone();
            let (want, got) = (&mut want[lead..], &mut got[lead..]);
            let mut staging = Staging::new(trajectories, got, true);
            assert!(staging.on());
            for slot in 0..per / 12 {
                for b in 0..trajectories {
                    let o = b * per + slot * 12;
                    let row: [f64; 12] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                    if slot < samples[b] {
                        want[o..o + 12].copy_from_slice(&row);
                        if staging.started(b) && rng.random_range(0..2) == 0 {
                            let at = staging.next(b);
                            staging.buffer()[at..at + 12].copy_from_slice(&row);
                            staging.staged::<L>(got, b, 12);
                        } else {
                            staging.push::<L>(got, b, o, &row);
                        }
                    } else if slot == samples[b] {
                        staging.finish(got, b);
                        got[o..(b + 1) * per].fill(f64::NAN);
                        want[o..(b + 1) * per].fill(f64::NAN);
                    }
                }
            }
            staging.finish_all(got);
            let same = want
                .iter()
                .zip(got.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "lead {lead}: the staged output differs");
        }
    }

    #[test]
    fn stages_write_what_ordinary_stores_write() {
        if F64x4::supported() {
            stages_write_what_stores_write::<F64x4>();
        }
        if F64x8::supported() {
            stages_write_what_stores_write::<F64x8>();
        }
    }

    /// Outputs asked not to be streamed have no stages.
    #[test]
    fn unstreamed_outputs_have_no_stages() {
        let out = vec![0.0; 64];
        assert!(!Staging::new(4, &out, false).on());
        assert!(Staging::new(4, &out, true).on());
    }
}
