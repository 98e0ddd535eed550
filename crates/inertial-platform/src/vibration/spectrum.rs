//! Windowed, zero-padded FFT and the interpolated spectral peak.

use std::f64::consts::PI;
use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

/// The FFT plan and its buffers, allocated once and reused by every call.
pub(crate) struct SpectrumWorkspace {
    fft: Arc<dyn Fft<f64>>,
    buffer: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for SpectrumWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectrumWorkspace")
            .field("fft_len", &self.buffer.len())
            .finish_non_exhaustive()
    }
}

impl Clone for SpectrumWorkspace {
    fn clone(&self) -> Self {
        // The plan is immutable and shared; only the buffers are per estimator.
        Self {
            fft: Arc::clone(&self.fft),
            buffer: self.buffer.clone(),
            scratch: self.scratch.clone(),
        }
    }
}

/// The strongest in-band spectral line of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpectralPeak {
    /// Interpolated peak frequency, Hz.
    pub frequency_hz: f64,
    /// The peak bin lies on the edge of the searched band (the true peak may lie outside).
    pub at_band_edge: bool,
}

impl SpectrumWorkspace {
    /// Plans a forward FFT of `fft_len` points (the planner runs once, here).
    pub fn new(fft_len: usize) -> Self {
        let fft = FftPlanner::new().plan_fft_forward(fft_len);
        let scratch = vec![Complex::new(0.0, 0.0); fft.get_inplace_scratch_len()];
        Self {
            fft,
            buffer: vec![Complex::new(0.0, 0.0); fft_len],
            scratch,
        }
    }

    /// Hann-windows `window - mean`, zero-pads it to the FFT length and returns the largest
    /// magnitude between `min_hz` and `max_hz`, refined by fitting a parabola to the log
    /// magnitudes of the peak bin and its neighbours (exact for a Gaussian-shaped lobe, and the
    /// zero-padded Hann main lobe is close to one).
    ///
    /// The caller guarantees `8 <= window.len() <= fft_len`, finite samples, and a band that
    /// covers at least one bin below the Nyquist bin.
    pub fn peak(
        &mut self,
        window: &[f64],
        mean: f64,
        sample_period_s: f64,
        min_hz: f64,
        max_hz: f64,
    ) -> SpectralPeak {
        let n = window.len();
        let m = self.buffer.len();
        let denom = (n - 1) as f64;
        for (i, slot) in self.buffer.iter_mut().enumerate() {
            *slot = match window.get(i) {
                Some(&y) => {
                    let hann = 0.5 - 0.5 * (2.0 * PI * i as f64 / denom).cos();
                    Complex::new((y - mean) * hann, 0.0)
                }
                None => Complex::new(0.0, 0.0),
            };
        }
        self.fft
            .process_with_scratch(&mut self.buffer, &mut self.scratch);

        let bins_per_hz = m as f64 * sample_period_s;
        // Neighbours of every candidate bin must exist: 1 <= k <= m - 2.
        let first = ((min_hz * bins_per_hz).ceil() as usize).max(1);
        let last = ((max_hz * bins_per_hz).floor() as usize)
            .min(m - 2)
            .max(first);
        let mut best = first;
        let mut best_norm = f64::NEG_INFINITY;
        for k in first..=last {
            let norm = self.buffer[k].norm_sqr();
            if norm > best_norm {
                best_norm = norm;
                best = k;
            }
        }
        let offset = log_parabola_offset(
            self.buffer[best - 1].norm(),
            self.buffer[best].norm(),
            self.buffer[best + 1].norm(),
        );
        SpectralPeak {
            frequency_hz: (best as f64 + offset) / bins_per_hz,
            at_band_edge: best == first || best == last,
        }
    }
}

/// Offset in bins (within +-0.5) of the vertex of the parabola through the log magnitudes of
/// three neighbouring bins; 0 when the three do not form a proper maximum.
fn log_parabola_offset(left: f64, centre: f64, right: f64) -> f64 {
    if !(left > 0.0 && centre > 0.0 && right > 0.0) {
        return 0.0;
    }
    let (l, c, r) = (left.ln(), centre.ln(), right.ln());
    let curvature = l - 2.0 * c + r;
    if curvature >= 0.0 {
        return 0.0;
    }
    (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parabola_vertex_of_a_gaussian_is_exact() {
        let gaussian = |x: f64| (-(x - 0.3) * (x - 0.3) / 2.0).exp();
        let offset = log_parabola_offset(gaussian(-1.0), gaussian(0.0), gaussian(1.0));
        assert!((offset - 0.3).abs() < 1e-12, "offset {offset}");
    }

    #[test]
    fn degenerate_neighbours_give_no_offset() {
        assert_eq!(log_parabola_offset(0.0, 1.0, 0.5), 0.0);
        assert_eq!(log_parabola_offset(1.0, 1.0, 1.0), 0.0);
        assert_eq!(log_parabola_offset(2.0, 1.0, 2.0), 0.0);
    }
}
