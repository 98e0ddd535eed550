//! Where the optimizer reads the time: the [`Clock`] trait, the real [`SystemClock`] (the
//! default) and a deterministic [`VirtualClock`] for tests and simulations.
//!
//! The deadline of a control step ([`ControllerSettings::deadline`](crate::ControllerSettings))
//! is checked against the controller's clock between batches of rollouts. With the real clock a
//! run's outcome depends on the machine's speed; with a virtual clock that something in the
//! loop advances deterministically (e.g. [`Slowed`](crate::faults::Slowed) by a fixed amount
//! per batch), where the deadline cuts an optimization is a function of the inputs alone, so
//! runs are bit-identical on any machine and for any thread count.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A source of the current time.
///
/// The controller reads it at the start and at the end of every control step (for
/// [`StepReport::elapsed`](crate::StepReport::elapsed) and the deadline), and with a deadline
/// the optimizer reads it before every group of batches (the check) and after it, always on
/// the thread that runs the step. A clock whose time moves only when those reads (or the model) advance it
/// makes the cut of an optimization a function of the inputs alone.
pub trait Clock: Send + Sync + fmt::Debug {
    /// The current time; never earlier than a previous read (a clock that goes back makes the
    /// elapsed time saturate at 0).
    fn now(&self) -> Instant;
}

/// The real monotonic clock ([`Instant::now`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SystemClock;

impl Clock for SystemClock {
    #[inline]
    fn now(&self) -> Instant {
        Instant::now()
    }
}

/// A clock that stands still until [`advance`](VirtualClock::advance)d: its time is the instant
/// it was made plus the sum of all advances (nanosecond resolution, shared between threads).
#[derive(Debug)]
pub struct VirtualClock {
    origin: Instant,
    nanos: AtomicU64,
}

impl Default for VirtualClock {
    fn default() -> Self {
        Self::new()
    }
}

impl VirtualClock {
    /// A clock at elapsed time 0.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
            nanos: AtomicU64::new(0),
        }
    }

    /// Moves the clock forward by `by` (saturating at about 584 years). Advances from several
    /// threads add up, whatever their order.
    pub fn advance(&self, by: Duration) {
        let by = u64::try_from(by.as_nanos()).unwrap_or(u64::MAX);
        // `fetch_update` with a saturating add: the closure never fails.
        let _ = self
            .nanos
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| {
                Some(n.saturating_add(by))
            });
    }

    /// Time advanced since the clock was made.
    pub fn elapsed(&self) -> Duration {
        Duration::from_nanos(self.nanos.load(Ordering::Relaxed))
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Instant {
        self.origin + self.elapsed()
    }
}

impl<C: Clock + ?Sized> Clock for std::sync::Arc<C> {
    fn now(&self) -> Instant {
        (**self).now()
    }
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now(&self) -> Instant {
        (**self).now()
    }
}
