//! The exact lookup table for models with two input features.
//!
//! Along each axis, values fall into classes that every split of the model treats alike: one
//! class per bin of the feature's unique thresholds for values with `|x| > 1e-35`; values with
//! `|x| <= 1e-35` compare as 0 in every split (as in LightGBM's predict API), so they join the bin
//! of 0, or form a class of their own when some split on the feature has missing type Zero; and a
//! class for NaN when some split has missing type NaN (otherwise NaN behaves like 0). The
//! table holds, for every pair of classes, the reference prediction at a representative point of
//! the cell, so a lookup is bit-identical to [`TreeEnsemble::predict_row`] for every point of it.

use super::bins::{BinLookup, NAN_FLAG, ZERO_FLAG, classify, count_below, next_down, next_up};
use crate::model::{TreeEnsemble, ZERO_THRESHOLD};

/// Rows whose classes [`GridTable::lookup_batch`] finds together (stack buffers).
const BATCH_CHUNK: usize = 64;

/// The value classes of one feature.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Axis {
    /// Sorted unique thresholds of the feature.
    thresholds: Vec<f64>,
    /// The exact bin search over `thresholds` (a bucket grid where that saves steps, as for the
    /// walk's row encoder).
    lookup: BinLookup,
    /// Class of a value: entries `0..=K` by bin for the other values, `K+1` for zero values
    /// (`|x| <= 1e-35`) when zero is distinct, `K+2` for NaN when NaN is distinct.
    class_of: Vec<u32>,
    /// Class flags that select the zero / NaN entries of `class_of` (others are ignored).
    flag_mask: u8,
    /// One representative value per class.
    representatives: Vec<f64>,
}

impl Axis {
    /// The classes of a feature with the given thresholds; `zero_distinct` / `nan_distinct` say
    /// whether splits with missing type Zero / NaN test it.
    pub fn new(thresholds: Vec<f64>, zero_distinct: bool, nan_distinct: bool) -> Self {
        let bins = thresholds.len() + 1;
        let mut class_of = vec![0u32; bins + 2];
        let mut representatives = Vec::new();
        let in_bin = |b: usize, x: f64| count_below(&thresholds, x) == b;
        // Every value with |x| <= 1e-35 (and NaN where it is not distinct) compares as 0, so
        // they all share the bin of 0 and, unless zero is distinct, the class of that bin.
        let zero_bin = count_below(&thresholds, 0.0);
        let mut zero_class = None;
        for b in 0..bins {
            let lo = if b > 0 {
                thresholds[b - 1]
            } else {
                f64::NEG_INFINITY
            };
            let hi = thresholds.get(b).copied().unwrap_or(f64::INFINITY);
            // A complete candidate list (see the module tests) for the interval (lo, hi] minus
            // [-1e-35, 1e-35].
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
            let mut class = nonzero.map(|x| push(&mut representatives, x));
            if b == zero_bin {
                // Zero gets its own class when some split tells it apart from the bin's other
                // values, or when the bin has no other values.
                let zero = match class {
                    Some(c) if !zero_distinct => c,
                    _ => push(&mut representatives, 0.0),
                };
                class = class.or(Some(zero));
                zero_class = Some(zero);
            }
            class_of[b] = class.unwrap_or(0); // bins without values are never looked up
        }
        class_of[bins] = zero_class.expect("0 lies in one bin");
        let mut flag_mask = if zero_distinct { ZERO_FLAG } else { 0 };
        if nan_distinct {
            class_of[bins + 1] = push(&mut representatives, f64::NAN);
            flag_mask |= NAN_FLAG;
        }
        Self {
            lookup: BinLookup::new(&thresholds),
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

    /// Calls `f(i, class(x(i)))` for `i` in `0..n`, in order, with the lookup's dispatch once
    /// for all values and, when no split on the feature tells zero or NaN apart (the common
    /// case), no flag tests at all.
    #[inline(always)]
    fn classes_each(&self, n: usize, x: impl Fn(usize) -> f64, mut f: impl FnMut(usize, u32)) {
        let class_of = &self.class_of;
        let thresholds = &self.thresholds;
        let mask = self.flag_mask;
        if mask == 0 {
            let item = |i| (classify(x(i)).0, ());
            self.lookup
                .count_below_each(thresholds, n, item, |i, bin, ()| f(i, class_of[bin]));
        } else {
            let bins = thresholds.len() + 1;
            let item = |i| classify(x(i));
            self.lookup
                .count_below_each(thresholds, n, item, |i, bin, flags| {
                    let flags = flags & mask;
                    // NaN (when distinct) wins over zero; NaN also carries ZERO_FLAG.
                    let index = if flags & NAN_FLAG != 0 {
                        bins + 1
                    } else if flags & ZERO_FLAG != 0 {
                        bins
                    } else {
                        bin
                    };
                    f(i, class_of[index]);
                });
        }
    }

    /// The class of the value `x` (the per-value definition the batched classes are tested
    /// against).
    #[cfg(test)]
    pub fn class(&self, x: f64) -> usize {
        let (x_num, flags) = classify(x);
        let bin = self.lookup.count_below(&self.thresholds, x_num);
        let flags = flags & self.flag_mask;
        let bins = self.thresholds.len() + 1;
        // NaN (when distinct) wins over zero; NaN also carries ZERO_FLAG.
        let index = if flags & NAN_FLAG != 0 {
            bins + 1
        } else if flags & ZERO_FLAG != 0 {
            bins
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
        let fill_row = |(cells, &x): (&mut [f64], &f64)| {
            for (cell, &y) in cells.iter_mut().zip(&axes[1].representatives) {
                *cell = model.predict_row(&[x, y]);
            }
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            values
                .par_chunks_mut(ny.max(1))
                .zip(axes[0].representatives.par_iter())
                .for_each(fill_row);
        }
        #[cfg(not(feature = "parallel"))]
        values
            .chunks_mut(ny.max(1))
            .zip(&axes[0].representatives)
            .for_each(fill_row);
        Self { axes, values }
    }

    /// Memory the table's values take.
    pub fn bytes(&self) -> usize {
        self.values.len() * std::mem::size_of::<f64>()
    }

    /// The predictions for the rows of `rows` (row-major, two values each) into `out`: each
    /// axis's classes for a chunk of rows at a time (one lookup dispatch per chunk and axis),
    /// then one load per row. The same values as [`lookup`](Self::lookup) per row.
    pub fn lookup_batch(&self, rows: &[f64], out: &mut [f64]) {
        let ny = self.axes[1].len();
        let mut cell = [0usize; BATCH_CHUNK];
        for (rows, out) in rows
            .chunks(2 * BATCH_CHUNK)
            .zip(out.chunks_mut(BATCH_CHUNK))
        {
            let n = out.len().min(rows.len() / 2);
            let cell = &mut cell[..n];
            let (xs, ys) = (|i: usize| rows[2 * i], |i: usize| rows[2 * i + 1]);
            self.axes[0].classes_each(n, xs, |i, c| cell[i] = c as usize * ny);
            self.axes[1].classes_each(n, ys, |i, c| cell[i] += c as usize);
            for (y, &c) in out.iter_mut().zip(cell.iter()) {
                *y = self.values[c];
            }
        }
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
            // Enough thresholds for a bucket grid (the batched lookup's other dispatch).
            (0..200).map(|i| f64::from(i) * 0.37 - 20.0).collect(),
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
                // The batched classes are the per-value ones.
                let mut classes = vec![u32::MAX; probes.len()];
                axis.classes_each(probes.len(), |i| probes[i], |i, c| classes[i] = c);
                for (&x, &c) in probes.iter().zip(&classes) {
                    assert_eq!(c as usize, axis.class(x), "t={t:?} zd={zd} nd={nd} x={x}");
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
