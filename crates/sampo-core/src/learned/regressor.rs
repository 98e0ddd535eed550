//! The [`Regressor`] trait: a fitted model mapping a feature row to one number.

use crate::scratch::Scratch;

/// Rows per chunk in the provided [`Regressor::predict_batch_add`] (a stack buffer, so that
/// accumulating never allocates).
const ADD_CHUNK: usize = 64;

/// A fitted single-output regression model: `f(row) -> f64` for rows of
/// [`num_features`](Regressor::num_features) values (NaN may mean "missing" to models that know
/// missing values, such as tree ensembles).
///
/// Object-safe (`Box<dyn Regressor>`, `&dyn Regressor` work) and `Send + Sync`, so one model can
/// be shared by all threads of the optimizer.
///
/// # Scratch
/// A model whose batched evaluation needs scratch memory (the compiled tree ensembles) overrides
/// [`predict_batch_with_scratch`](Regressor::predict_batch_with_scratch) and keeps its buffers in
/// the caller's [`Scratch`]: the hot path (NARX dynamics inside the optimizer) passes one per
/// batch, so it neither locks nor allocates. Models without scratch need no code for it.
///
/// # Contract for implementations
/// [`predict_batch`](Regressor::predict_batch) must give every row exactly (bit for bit) the value
/// [`predict_row`](Regressor::predict_row) gives it, whatever the batch size or the other rows:
/// NARX dynamics rely on it so that batched and per-sample rollouts agree.
///
/// # Example
/// ```
/// use sampo_core::learned::Regressor;
///
/// /// f(x) = 2 x0 - x1.
/// struct Plane;
///
/// impl Regressor for Plane {
///     fn num_features(&self) -> usize {
///         2
///     }
///     fn predict_row(&self, row: &[f64]) -> f64 {
///         2.0 * row[0] - row[1]
///     }
/// }
///
/// let rows = [1.0, 1.0, 3.0, 2.0];
/// let mut out = [0.0; 2];
/// Plane.predict_batch(&rows, &mut out);
/// assert_eq!(out, [1.0, 4.0]);
/// ```
pub trait Regressor: Send + Sync {
    /// Number of values in a row.
    fn num_features(&self) -> usize;

    /// The prediction for one row (`row.len() == num_features()`).
    fn predict_row(&self, row: &[f64]) -> f64;

    /// Predictions for `out.len()` rows stored row-major in `rows`
    /// (`rows.len() == out.len() * num_features()`); row `i` is written to `out[i]`.
    ///
    /// The provided version calls [`predict_row`](Regressor::predict_row) per row; models with a
    /// faster batched evaluation override it. If the lengths disagree, the complete rows that fit
    /// both are evaluated and every other entry of `out` is set to NaN, so a caller's shape bug
    /// shows up as a non-finite prediction (which the optimizer excludes) rather than stale data.
    fn predict_batch(&self, rows: &[f64], out: &mut [f64]) {
        let n = self.num_features();
        if n == 0 {
            out.iter_mut().for_each(|o| *o = self.predict_row(&[]));
            return;
        }
        let mut filled = 0;
        for (row, o) in rows.chunks_exact(n).zip(out.iter_mut()) {
            *o = self.predict_row(row);
            filled += 1;
        }
        out[filled..].iter_mut().for_each(|o| *o = f64::NAN);
    }

    /// [`predict_batch`](Regressor::predict_batch) with caller-owned scratch memory (see
    /// [`Scratch`]); the same predictions. The provided version ignores the scratch.
    fn predict_batch_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        let _ = scratch;
        self.predict_batch(rows, out);
    }

    /// Adds the predictions to `out`: `out[i] += f(row_i)`, with the same layout as
    /// [`predict_batch`](Regressor::predict_batch). The provided version calls
    /// [`predict_batch_add_with_scratch`](Regressor::predict_batch_add_with_scratch) with an
    /// empty scratch.
    fn predict_batch_add(&self, rows: &[f64], out: &mut [f64]) {
        self.predict_batch_add_with_scratch(rows, out, &mut Scratch::new());
    }

    /// [`predict_batch_add`](Regressor::predict_batch_add) with caller-owned scratch memory.
    ///
    /// The provided version evaluates chunks of rows with
    /// [`predict_batch_with_scratch`](Regressor::predict_batch_with_scratch) into a stack buffer
    /// and adds them, so it uses an overridden batched path and allocates nothing of its own.
    /// Each `out[i]` gets exactly `out[i] + predict_row(row_i)`.
    fn predict_batch_add_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
        let n = self.num_features();
        let mut buffer = [0.0; ADD_CHUNK];
        let rows_available = rows.len().checked_div(n).unwrap_or(out.len());
        let total = out.len().min(rows_available);
        let mut start = 0;
        while start < total {
            let len = (total - start).min(ADD_CHUNK);
            let chunk = &mut buffer[..len];
            self.predict_batch_with_scratch(&rows[start * n..(start + len) * n], chunk, scratch);
            for (o, p) in out[start..start + len].iter_mut().zip(chunk.iter()) {
                *o += *p;
            }
            start += len;
        }
    }
}

/// Forwards every method (overridden batched paths included).
macro_rules! forward_regressor {
    ($($target:ty),*) => {$(
        impl<R: Regressor + ?Sized> Regressor for $target {
            fn num_features(&self) -> usize {
                (**self).num_features()
            }
            fn predict_row(&self, row: &[f64]) -> f64 {
                (**self).predict_row(row)
            }
            fn predict_batch(&self, rows: &[f64], out: &mut [f64]) {
                (**self).predict_batch(rows, out);
            }
            fn predict_batch_with_scratch(&self, rows: &[f64], out: &mut [f64], scratch: &mut Scratch) {
                (**self).predict_batch_with_scratch(rows, out, scratch);
            }
            fn predict_batch_add(&self, rows: &[f64], out: &mut [f64]) {
                (**self).predict_batch_add(rows, out);
            }
            fn predict_batch_add_with_scratch(
                &self,
                rows: &[f64],
                out: &mut [f64],
                scratch: &mut Scratch,
            ) {
                (**self).predict_batch_add_with_scratch(rows, out, scratch);
            }
        }
    )*};
}

forward_regressor!(&R, Box<R>, std::sync::Arc<R>);
