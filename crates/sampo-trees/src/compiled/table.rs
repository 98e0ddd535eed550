//! The exact lookup table for models with two input features.
//!
//! Along each axis, values fall into classes that every split of the model treats alike: one
//! class per bin of the feature's unique thresholds, split further into zero (`|x| <= 1e-35`) and
//! non-zero values when some split on the feature has missing type Zero, plus a class for NaN when
//! some split has missing type NaN (otherwise NaN behaves like 0, as LightGBM treats it). The
//! table holds, for every pair of classes, the reference prediction at a representative point of
//! the cell, so a lookup is bit-identical to [`TreeEnsemble::predict_row`] for every point of it.

use rayon::prelude::*;

use super::bins::{NAN_FLAG, ZERO_FLAG, classify, count_below, next_down, next_up};
use crate::model::{TreeEnsemble, ZERO_THRESHOLD};

/// The value classes of one feature.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Axis {
    /// Sorted unique thresholds of the feature.
    thresholds: Vec<f64>,
    /// Class of a value by bin: entries `0..=K` for non-zero (or all) values, `K+1..=2K+1` for
    /// zero values, and `2K+2` for NaN.
    class_of: Vec<u32>,
    /// Class flags that select the zero / NaN parts of `class_of` (others are ignored).
    flag_mask: u8,
    /// One representative value per class.
    representatives: Vec<f64>,
}

impl Axis {
    /// The classes of a feature with the given thresholds; `zero_distinct` / `nan_distinct` say
    /// whether splits with missing type Zero / NaN test it.
    pub fn new(thresholds: Vec<f64>, zero_distinct: bool, nan_distinct: bool) -> Self {
        let bins = thresholds.len() + 1;
        let mut class_of = vec![0u32; 2 * bins + 1];
        let mut representatives = Vec::new();
        let in_bin = |b: usize, x: f64| count_below(&thresholds, x) == b;
        for b in 0..bins {
            let lo = if b > 0 {
                thresholds[b - 1]
            } else {
                f64::NEG_INFINITY
            };
            let hi = thresholds.get(b).copied().unwrap_or(f64::INFINITY);
            // Complete candidate lists (see the module tests): the interval (lo, hi] minus or
            // intersected with [-1e-35, 1e-35].
            let nonzero = [
                hi,
                f64::INFINITY,
                f64::NEG_INFINITY,
                next_up(lo),
                next_down(-ZERO_THRESHOLD),
                next_up(ZERO_THRESHOLD),
            ]
            .into_iter()
            .find(|&x| in_bin(b, x) && x.abs() > ZERO_THRESHOLD);
            let zero = [hi, ZERO_THRESHOLD, 0.0]
                .into_iter()
                .find(|&x| in_bin(b, x) && x.abs() <= ZERO_THRESHOLD);
            if zero_distinct {
                let nz = nonzero.map(|x| push(&mut representatives, x));
                let z = zero.map(|x| push(&mut representatives, x));
                class_of[b] = nz.or(z).unwrap_or(0);
                class_of[bins + b] = z.or(nz).unwrap_or(0);
            } else if let Some(x) = nonzero.or(zero) {
                let c = push(&mut representatives, x);
                class_of[b] = c;
                class_of[bins + b] = c;
            }
        }
        let mut flag_mask = if zero_distinct { ZERO_FLAG } else { 0 };
        if nan_distinct {
            class_of[2 * bins] = push(&mut representatives, f64::NAN);
            flag_mask |= NAN_FLAG;
        }
        Self {
            thresholds,
            class_of,
            flag_mask,
            representatives,
        }
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.representatives.len()
    }

    /// The class of the value `x`.
    #[inline]
    pub fn class(&self, x: f64) -> usize {
        let (x_num, flags) = classify(x);
        let bin = count_below(&self.thresholds, x_num);
        let flags = flags & self.flag_mask;
        let bins = self.thresholds.len() + 1;
        // NaN (when distinct) wins over zero; NaN also carries ZERO_FLAG.
        let index = if flags & NAN_FLAG != 0 {
            2 * bins
        } else if flags & ZERO_FLAG != 0 {
            bins + bin
        } else {
            bin
        };
        self.class_of[index] as usize
    }
}

fn push(v: &mut Vec<f64>, x: f64) -> u32 {
    v.push(x);
    (v.len() - 1) as u32
}

/// The table of predictions over the classes of two features.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct GridTable {
    axes: [Axis; 2],
    /// Prediction per cell, `values[class_0 * axes[1].len() + class_1]`.
    values: Vec<f64>,
}

impl GridTable {
    /// Bytes a table over these axes takes, or `None` when that overflows.
    pub fn bytes_for(axes: &[Axis; 2]) -> Option<usize> {
        axes[0]
            .len()
            .checked_mul(axes[1].len())?
            .checked_mul(std::mem::size_of::<f64>())
    }

    /// Evaluate the reference model on a representative point of every cell.
    pub fn build(model: &TreeEnsemble, axes: [Axis; 2]) -> Self {
        let ny = axes[1].len();
        let mut values = vec![0.0; axes[0].len() * ny];
        values
            .par_chunks_mut(ny.max(1))
            .zip(axes[0].representatives.par_iter())
            .for_each(|(cells, &x)| {
                for (cell, &y) in cells.iter_mut().zip(&axes[1].representatives) {
                    *cell = model.predict_row(&[x, y]);
                }
            });
        Self { axes, values }
    }

    /// Memory the table's values take.
    pub fn bytes(&self) -> usize {
        self.values.len() * std::mem::size_of::<f64>()
    }

    /// The prediction for the row `(x, y)`.
    #[inline]
    pub fn lookup(&self, x: f64, y: f64) -> f64 {
        let i = self.axes[0].class(x);
        let j = self.axes[1].class(y);
        self.values[i * self.axes[1].len() + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every class's representative maps back to that class, and values near every threshold
    /// and around the zero band map to a class whose representative lies in the same bin with
    /// the same zero / NaN status.
    #[test]
    fn representatives_round_trip_and_classes_are_consistent() {
        let z = ZERO_THRESHOLD;
        let sets: Vec<Vec<f64>> = vec![
            vec![],
            vec![0.0],
            vec![-z, z],
            vec![next_down(-z), -1e-36, 1e-36, z],
            vec![f64::NEG_INFINITY, -1.0, 0.5, f64::INFINITY],
            vec![1.0000000180025095e-35, 2.0],
        ];
        for t in sets {
            for (zd, nd) in [(false, false), (true, false), (false, true), (true, true)] {
                let axis = Axis::new(t.clone(), zd, nd);
                for (c, &rep) in axis.representatives.iter().enumerate() {
                    assert_eq!(axis.class(rep), c, "t={t:?} zd={zd} nd={nd} rep={rep}");
                }
                let mut probes = vec![0.0, -0.0, z, -z, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
                for &v in &t {
                    probes.extend([v, next_up(v), next_down(v)]);
                }
                for x in probes {
                    let rep = axis.representatives[axis.class(x)];
                    let (xn, fx) = classify(x);
                    let (rn, fr) = classify(rep);
                    assert_eq!(count_below(&t, xn), count_below(&t, rn), "x={x} rep={rep}");
                    assert_eq!(fx & axis.flag_mask, fr & axis.flag_mask, "x={x} rep={rep}");
                }
            }
        }
    }
}
