//! A pure transport delay (dead time) on one command channel: the value commanded at time
//! `t` acts on the actuator from `t + d` on, until the next command's release time.
//!
//! Commands are held (zero-order hold) from one [`super::Plant::advance`] call to the next,
//! so the delayed input is piecewise constant with its switches at `t_k + d`. The line
//! keeps the commands in flight as `(t_k + d, u_k)` in a ring buffer; the plant integrates
//! up to each release time and restarts its RK4 substeps there, so the delay is exact for
//! any `d` (not only multiples of the integration step), to floating-point rounding.
//!
//! The one approximation: a command released less than `min_spacing` (the plant's
//! `integration_dt`) after the previous one in flight replaces it, so a command held for
//! less than one integration step is lost. That bounds the commands in flight by
//! `d / min_spacing + 1`, which sizes the buffer.
//!
//! # Memory
//! [`DelayLine::new`] allocates the buffer; nothing else allocates.

/// A delay line of one scalar command (module doc).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DelayLine {
    /// `d`, the dead time \[s\].
    delay: f64,
    /// Shortest distance between two release times \[s\].
    min_spacing: f64,
    /// Ring buffer of `(release time [s], value)`, oldest at `head`.
    buf: Box<[(f64, f64)]>,
    /// Index of the oldest entry.
    head: usize,
    /// Number of entries in flight.
    len: usize,
    /// The value acting on the actuator now.
    current: f64,
}

impl DelayLine {
    /// A line of dead time `delay` \[s\] (`>= 0`) whose actuator receives `initial` until the
    /// first command is released; `min_spacing > 0` \[s\] as in the module doc.
    pub(crate) fn new(delay: f64, min_spacing: f64, initial: f64) -> Self {
        let cap = if delay > 0.0 {
            (delay / min_spacing).ceil() as usize + 2
        } else {
            0
        };
        Self {
            delay,
            min_spacing,
            buf: vec![(0.0, 0.0); cap].into_boxed_slice(),
            head: 0,
            len: 0,
            current: initial,
        }
    }

    /// The value acting now.
    pub(crate) fn current(&self) -> f64 {
        self.current
    }

    /// A command `value` issued at time `t` \[s\]. With no delay it acts at once.
    pub(crate) fn push(&mut self, t: f64, value: f64) {
        if self.delay == 0.0 {
            self.current = value;
            return;
        }
        let release = t + self.delay;
        let cap = self.buf.len();
        if self.len > 0 {
            let last = (self.head + self.len - 1) % cap;
            if release - self.buf[last].0 < self.min_spacing || self.len == cap {
                self.buf[last].1 = value;
                return;
            }
        }
        self.buf[(self.head + self.len) % cap] = (release, value);
        self.len += 1;
    }

    /// Release time \[s\] of the oldest command in flight, if any.
    pub(crate) fn next_release(&self) -> Option<f64> {
        (self.len > 0).then(|| self.buf[self.head].0)
    }

    /// Makes every command released at or before `t` \[s\] act (the latest of them wins).
    pub(crate) fn release_until(&mut self, t: f64) {
        let cap = self.buf.len();
        while self.len > 0 && self.buf[self.head].0 <= t {
            self.current = self.buf[self.head].1;
            self.head = (self.head + 1) % cap;
            self.len -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_delay_acts_at_once_and_holds_no_buffer() {
        let mut d = DelayLine::new(0.0, 1e-3, 0.5);
        assert_eq!(d.current(), 0.5);
        d.push(1.0, 2.0);
        assert_eq!(d.current(), 2.0);
        assert_eq!(d.next_release(), None);
        assert!(d.buf.is_empty());
    }

    #[test]
    fn commands_release_in_order_and_close_ones_merge() {
        let mut d = DelayLine::new(0.1, 1e-3, 0.0);
        for k in 0..10 {
            d.push(0.02 * k as f64, k as f64);
        }
        assert_eq!(d.len, 10); // none released yet
        d.release_until(0.1 + 0.02 * 3.0);
        assert_eq!(d.current(), 3.0);
        assert_eq!(d.next_release(), Some(0.1 + 0.02 * 4.0));
        // A command 0.5 ms after the last one replaces it.
        d.push(0.18 + 0.5e-3, 42.0);
        d.release_until(10.0);
        assert_eq!(d.current(), 42.0);
        assert_eq!(d.len, 0);
    }

    #[test]
    fn never_exceeds_capacity() {
        let mut d = DelayLine::new(0.05, 1e-3, 0.0);
        let cap = d.buf.len();
        // Commands every 0.1 ms: the merge rule keeps the count bounded.
        for k in 0..2000 {
            d.push(1e-4 * k as f64, k as f64);
            d.release_until(1e-4 * k as f64);
            assert!(d.len <= cap);
        }
    }
}
