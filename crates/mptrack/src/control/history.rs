//! The commands in flight through the dead times (`CommandHistory`), private to the
//! feedback-feedforward controller.

use crate::model::{Input, NU, idx};

/// The commands sent in the last `capacity` feedback steps, newest last: what is in flight
/// through the dead times.
#[derive(Debug, Clone)]
pub(super) struct CommandHistory {
    /// `(t_sent, u)` in a ring, `len <= capacity`.
    ring: Vec<(f64, Input)>,
    /// Index of the oldest entry.
    head: usize,
    len: usize,
    /// What acted before the first command was sent.
    initial: Input,
}

impl CommandHistory {
    pub(super) fn new(capacity: usize, initial: Input) -> Self {
        Self {
            ring: vec![(f64::NEG_INFINITY, initial); capacity.max(1)],
            head: 0,
            len: 0,
            initial,
        }
    }

    pub(super) fn push(&mut self, t: f64, u: Input) {
        let cap = self.ring.len();
        if self.len < cap {
            self.ring[(self.head + self.len) % cap] = (t, u);
            self.len += 1;
        } else {
            self.ring[self.head] = (t, u);
            self.head = (self.head + 1) % cap;
        }
    }

    /// The newest command sent at or before `tau` (the initial input before the first).
    pub(super) fn at(&self, tau: f64) -> Input {
        let cap = self.ring.len();
        for j in (0..self.len).rev() {
            let (ts, u) = self.ring[(self.head + j) % cap];
            if ts <= tau + 1e-9 {
                return u;
            }
        }
        self.initial
    }

    /// The input acting at time `tau` through the dead times `delay = [d_1, d_2]`:
    /// channel `i` is the command sent at `tau - d_i`.
    pub(super) fn acting(&self, tau: f64, delay: &[f64; NU]) -> Input {
        Input::new(
            self.at(tau - delay[0])[idx::DELTA_IN],
            self.at(tau - delay[1])[idx::ALPHA_IN],
        )
    }

    /// Channel `i`'s time average over `[a, b]` of the commands sent (`b > a`). A command is
    /// in force from its send time to the next one's (the times compare with the slack of
    /// [`Self::at`]); when one command covers the interval, it is returned bit for bit.
    pub(super) fn mean(&self, a: f64, b: f64, i: usize) -> f64 {
        let cap = self.ring.len();
        let (mut sum, mut end) = (0.0, b);
        for j in (0..self.len).rev() {
            let (ts, u) = self.ring[(self.head + j) % cap];
            let start = (ts - 1e-9).max(a);
            if start < end {
                if start <= a && end >= b {
                    return u[i];
                }
                sum += u[i] * (end - start);
                end = start;
            }
            if end <= a {
                return sum / (b - a);
            }
        }
        if end >= b {
            return self.initial[i];
        }
        (sum + self.initial[i] * (end - a)) / (b - a)
    }

    /// The input that acted over `[t0, t1]` through the dead times, averaged per channel:
    /// with a dead time that is not a multiple of the command interval, a command's switch
    /// falls inside the interval, and `acting(t0)` would hold the older command for all
    /// of it.
    pub(super) fn acting_over(&self, t0: f64, t1: f64, delay: &[f64; NU]) -> Input {
        if t1 <= t0 {
            return self.acting(t0, delay);
        }
        Input::new(
            self.mean(t0 - delay[0], t1 - delay[0], idx::DELTA_IN),
            self.mean(t0 - delay[1], t1 - delay[1], idx::ALPHA_IN),
        )
    }
}
