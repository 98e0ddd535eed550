//! [`Scratch`]: caller-owned, type-erased scratch memory for the batched hot paths
//! ([`Dynamics::step_batch_with_scratch`](crate::Dynamics::step_batch_with_scratch),
//! [`Regressor::predict_batch_with_scratch`](crate::learned::Regressor::predict_batch_with_scratch)).
//!
//! The caller owns one `Scratch` per concurrently running batch (the optimizer's workspace holds
//! one per batch) and passes it in, as RustFFT's `process_with_scratch` does: the model finds its
//! buffers there, grown on the first calls and reused afterwards, so the hot path neither locks
//! nor allocates. The model decides what the buffers are ([`Scratch::get`]); a model built from
//! parts gives each part a scratch of its own ([`Scratch::parts`]). A model that needs no scratch
//! ignores it.

use std::any::Any;

/// Scratch memory a model keeps between calls, owned by the caller.
///
/// Empty when made (no allocation); a model's first call puts its buffers in. Cloning gives an
/// empty scratch (the contents are only buffers, rebuilt on demand).
///
/// # Example
/// ```
/// use sampo_core::Scratch;
///
/// let mut scratch = Scratch::new();
/// let rows: &mut Vec<f64> = scratch.get();
/// rows.resize(8, 0.0);
/// // The next call finds the same buffer.
/// assert_eq!(scratch.get::<Vec<f64>>().len(), 8);
/// // A model of two parts: its own buffer, and one scratch per part.
/// let (own, parts) = scratch.parts::<Vec<f64>>(2);
/// assert_eq!((own.len(), parts.len()), (8, 2));
/// ```
#[derive(Default)]
pub struct Scratch {
    buffers: Option<Box<dyn Any + Send + Sync>>,
    parts: Vec<Scratch>,
}

impl Scratch {
    /// An empty scratch.
    pub fn new() -> Self {
        Self::default()
    }

    /// The model's buffers of type `T`, made with `T::default()` on first use (or when the
    /// scratch held another type, e.g. after being passed to another model).
    pub fn get<T: Any + Send + Sync + Default>(&mut self) -> &mut T {
        buffers_of(&mut self.buffers)
    }

    /// The buffers of type `T` and `n` scratches for the model's parts (grown once).
    pub fn parts<T: Any + Send + Sync + Default>(&mut self, n: usize) -> (&mut T, &mut [Scratch]) {
        if self.parts.len() < n {
            self.parts.resize_with(n, Scratch::new);
        }
        (buffers_of(&mut self.buffers), &mut self.parts[..n])
    }
}

/// The `T` in `slot`, replacing whatever else it held by `T::default()`.
fn buffers_of<T: Any + Send + Sync + Default>(
    slot: &mut Option<Box<dyn Any + Send + Sync>>,
) -> &mut T {
    if !slot.as_ref().is_some_and(|b| b.is::<T>()) {
        *slot = Some(Box::new(T::default()));
    }
    match slot.as_mut().and_then(|b| b.downcast_mut::<T>()) {
        Some(buffers) => buffers,
        None => unreachable!("the slot holds a `T`: checked or stored just above"),
    }
}

impl Clone for Scratch {
    /// An empty scratch: the contents are buffers, rebuilt on demand.
    fn clone(&self) -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scratch")
            .field("filled", &self.buffers.is_some())
            .field("parts", &self.parts)
            .finish()
    }
}
