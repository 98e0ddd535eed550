//! Per-feature quantile bins, built the way LightGBM's `BinMapper::FindBin` builds them.
//!
//! Distinct values are counted (zeros implicitly, as LightGBM samples only non-zero values), zero
//! gets a bin of its own `(-1e-35, 1e-35]`, negative and positive values are binned separately by
//! the greedy equal-count rule, and every bin's upper bound lies just above the midpoint between
//! two adjacent distinct values. A feature with NaN in the sample gets a last bin for NaN.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::Dataset;
use crate::model::MissingType;

/// LightGBM's `kZeroThreshold`: the float literal `1e-35f`, widened to double
/// (1.0000000180025095e-35). Values within it count as zero and bound the zero bin.
pub(crate) const ZERO_THRESHOLD: f64 = 1e-35_f32 as f64;

/// LightGBM's `kSparseThreshold`.
const SPARSE_THRESHOLD: f64 = 0.7;

/// Bin boundaries of one feature.
#[derive(Debug, Clone)]
pub(crate) struct BinMapper {
    /// Upper bound of each bin (`x <= bound`); with [`MissingType::NaN`] the last entry is the NaN bin.
    upper_bounds: Vec<f64>,
    missing: MissingType,
    min_value: f64,
    max_value: f64,
    /// True when no split on this feature can satisfy `min_data_in_leaf` (LightGBM's pre-filter).
    trivial: bool,
    /// LightGBM's `most_freq_bin`: the fullest bin, or the bin of zero unless the fullest bin
    /// holds at least 70% of the rows. LightGBM leaves bin 0 out of its histograms when it is the
    /// most frequent one, which changes how a forward scan starts (see `split`).
    most_freq_bin: u32,
}

impl BinMapper {
    /// Bins for one feature from its sampled values (NaN = missing) out of `total` sampled rows.
    pub(crate) fn find(
        sample: &[f64],
        max_bin: usize,
        min_data_in_bin: usize,
        min_split_data: usize,
        use_missing: bool,
    ) -> Self {
        let total = sample.len();
        // LightGBM keeps only values that are not (near) zero; zeros are counted implicitly.
        let mut values: Vec<f64> = sample
            .iter()
            .copied()
            .filter(|v| v.is_nan() || v.abs() > ZERO_THRESHOLD)
            .collect();
        let with_nan = values.len();
        values.retain(|v| !v.is_nan());
        let na_count = if use_missing {
            with_nan - values.len()
        } else {
            0
        };
        let missing = if use_missing && na_count > 0 {
            MissingType::NaN
        } else {
            MissingType::None
        };
        // Without missing handling NaN counts as zero.
        let zero_count = total - values.len() - na_count;
        values.sort_by(f64::total_cmp);

        let (distinct, counts) = distinct_values(&values, zero_count);
        let min_value = distinct[0];
        let max_value = distinct[distinct.len() - 1];
        let mut upper_bounds = if missing == MissingType::NaN {
            let mut b = find_bin_with_zero_as_one_bin(
                &distinct,
                &counts,
                max_bin - 1,
                total - na_count,
                min_data_in_bin,
            );
            b.push(f64::NAN);
            b
        } else {
            find_bin_with_zero_as_one_bin(&distinct, &counts, max_bin, total, min_data_in_bin)
        };
        upper_bounds.shrink_to_fit();

        let mut mapper = Self {
            upper_bounds,
            missing,
            min_value,
            max_value,
            trivial: false,
            most_freq_bin: 0,
        };
        let mut count_in_bin = vec![0usize; mapper.num_bins()];
        let mut bin = 0;
        for (&v, &c) in distinct.iter().zip(&counts) {
            while bin + 1 < mapper.num_bins() && v > mapper.upper_bounds[bin] {
                bin += 1;
            }
            count_in_bin[bin] += c;
        }
        if missing == MissingType::NaN {
            count_in_bin[mapper.num_bins() - 1] = na_count;
        }
        mapper.trivial = mapper.num_bins() <= 1 || !can_split(&count_in_bin, total, min_split_data);
        if !mapper.trivial {
            let default_bin = mapper.value_to_bin(0.0);
            let mut most = 0;
            for (bin, &c) in count_in_bin.iter().enumerate() {
                if c > count_in_bin[most] {
                    most = bin;
                }
            }
            let sparse_rate = count_in_bin[most] as f64 / total as f64;
            mapper.most_freq_bin = if most as u32 != default_bin && sparse_rate < SPARSE_THRESHOLD {
                default_bin
            } else {
                most as u32
            };
        }
        mapper
    }

    /// Number of bins, the NaN bin included.
    #[inline]
    pub(crate) fn num_bins(&self) -> usize {
        self.upper_bounds.len()
    }

    /// How this feature's splits treat missing values.
    #[inline]
    pub(crate) fn missing_type(&self) -> MissingType {
        self.missing
    }

    /// Whether training ignores this feature (one bin, or no split meets `min_data_in_leaf`).
    #[inline]
    pub(crate) fn is_trivial(&self) -> bool {
        self.trivial
    }

    /// LightGBM's most frequent bin (see the field).
    #[inline]
    pub(crate) fn most_freq_bin(&self) -> u32 {
        self.most_freq_bin
    }

    /// The NaN bin, if the feature has one.
    #[inline]
    pub(crate) fn nan_bin(&self) -> Option<u32> {
        (self.missing == MissingType::NaN).then(|| self.num_bins() as u32 - 1)
    }

    /// The bin of `x` (LightGBM's `ValueToBin`).
    pub(crate) fn value_to_bin(&self, x: f64) -> u32 {
        let mut x = x;
        if x.is_nan() {
            if let Some(bin) = self.nan_bin() {
                return bin;
            }
            x = 0.0;
        }
        let searchable = if self.missing == MissingType::NaN {
            &self.upper_bounds[..self.num_bins() - 1]
        } else {
            &self.upper_bounds[..]
        };
        // The first bin whose upper bound is >= x; the last bound is +inf.
        let bin = searchable.partition_point(|&bound| bound < x);
        bin.min(searchable.len() - 1) as u32
    }

    /// The threshold of a split after `bin`: its upper bound, as LightGBM 4.7.0's
    /// `BinMapper::BinToValue`. A split after the last bin of numbers (only NaN goes right) has
    /// the threshold `+inf`, which LightGBM writes as `inf` in its model files (it clamps to
    /// +-1e300 only in its JSON dump): `+inf` inputs go left with the other numbers.
    pub(crate) fn threshold(&self, bin: u32) -> f64 {
        self.upper_bounds[bin as usize]
    }

    /// LightGBM's `feature_infos` entry: `[min:max]`, or `none` for an unused feature.
    pub(crate) fn info(&self) -> String {
        if self.trivial {
            "none".to_owned()
        } else {
            format!(
                "[{}:{}]",
                format_g17(self.min_value),
                format_g17(self.max_value)
            )
        }
    }
}

/// Sorted distinct values (equal neighbours merged, keeping the larger) with their counts; the
/// implicit zeros are inserted where they belong.
fn distinct_values(sorted: &[f64], zero_count: usize) -> (Vec<f64>, Vec<usize>) {
    let mut distinct = Vec::new();
    let mut counts = Vec::new();
    if sorted.is_empty() || (sorted[0] > 0.0 && zero_count > 0) {
        distinct.push(0.0);
        counts.push(zero_count);
    }
    if let Some(&first) = sorted.first() {
        distinct.push(first);
        counts.push(1);
    }
    for pair in sorted.windows(2) {
        let (prev, cur) = (pair[0], pair[1]);
        if !equal_ordered(prev, cur) {
            if prev < 0.0 && cur > 0.0 {
                distinct.push(0.0);
                counts.push(zero_count);
            }
            distinct.push(cur);
            counts.push(1);
        } else {
            *distinct.last_mut().expect("non-empty") = cur;
            *counts.last_mut().expect("non-empty") += 1;
        }
    }
    if sorted.last().is_some_and(|&v| v < 0.0) && zero_count > 0 {
        distinct.push(0.0);
        counts.push(zero_count);
    }
    (distinct, counts)
}

/// `b <= nextafter(a, +inf)` for `a <= b` (LightGBM's `CheckDoubleEqualOrdered`).
#[inline]
fn equal_ordered(a: f64, b: f64) -> bool {
    b <= next_up(a)
}

/// The smallest double above `a` (`std::nextafter(a, INFINITY)`).
fn next_up(a: f64) -> f64 {
    if a.is_nan() || a == f64::INFINITY {
        return a;
    }
    if a == 0.0 {
        return f64::from_bits(1);
    }
    let bits = a.to_bits();
    if a > 0.0 {
        f64::from_bits(bits + 1)
    } else {
        f64::from_bits(bits - 1)
    }
}

/// Negative values, zero and positive values binned separately (LightGBM's
/// `FindBinWithZeroAsOneBin`).
fn find_bin_with_zero_as_one_bin(
    distinct: &[f64],
    counts: &[usize],
    max_bin: usize,
    total: usize,
    min_data_in_bin: usize,
) -> Vec<f64> {
    let mut left_data = 0usize;
    let mut zero_data = 0usize;
    let mut right_data = 0usize;
    for (&v, &c) in distinct.iter().zip(counts) {
        if v <= -ZERO_THRESHOLD {
            left_data += c;
        } else if v > ZERO_THRESHOLD {
            right_data += c;
        } else {
            zero_data += c;
        }
    }
    let left_end = distinct
        .iter()
        .position(|&v| v > -ZERO_THRESHOLD)
        .unwrap_or(distinct.len());

    let mut bounds = Vec::new();
    if left_end > 0 && max_bin > 1 {
        let share = left_data as f64 / (total - zero_data) as f64;
        let left_max_bin = ((share * (max_bin - 1) as f64) as usize).max(1);
        bounds = greedy_find_bin(
            &distinct[..left_end],
            &counts[..left_end],
            left_max_bin,
            left_data,
            min_data_in_bin,
        );
        if let Some(last) = bounds.last_mut() {
            *last = -ZERO_THRESHOLD;
        }
    }
    let right_start = distinct[left_end..]
        .iter()
        .position(|&v| v > ZERO_THRESHOLD)
        .map(|p| p + left_end);
    let right_max_bin = (max_bin - 1).saturating_sub(bounds.len());
    match right_start {
        Some(start) if right_max_bin > 0 => {
            let right = greedy_find_bin(
                &distinct[start..],
                &counts[start..],
                right_max_bin,
                right_data,
                min_data_in_bin,
            );
            bounds.push(ZERO_THRESHOLD);
            bounds.extend(right);
        }
        _ => bounds.push(f64::INFINITY),
    }
    bounds
}

/// Greedy equal-count bins over sorted distinct values (LightGBM's `GreedyFindBin`).
fn greedy_find_bin(
    distinct: &[f64],
    counts: &[usize],
    max_bin: usize,
    total: usize,
    min_data_in_bin: usize,
) -> Vec<f64> {
    let n = distinct.len();
    let mut bounds = Vec::new();
    let push_bound = |bounds: &mut Vec<f64>, value: f64| -> bool {
        if bounds
            .last()
            .is_none_or(|&last| !equal_ordered(last, value))
        {
            bounds.push(value);
            true
        } else {
            false
        }
    };
    if n <= max_bin {
        let mut in_bin = 0;
        for i in 0..n - 1 {
            in_bin += counts[i];
            if in_bin >= min_data_in_bin
                && push_bound(&mut bounds, next_up((distinct[i] + distinct[i + 1]) / 2.0))
            {
                in_bin = 0;
            }
        }
        bounds.push(f64::INFINITY);
        return bounds;
    }

    let max_bin = (max_bin.min(total / min_data_in_bin)).max(1);
    let mut mean_bin_size = total as f64 / max_bin as f64;
    let mut rest_bin_cnt = max_bin as i64;
    let mut rest_sample_cnt = total as i64;
    let is_big: Vec<bool> = counts.iter().map(|&c| c as f64 >= mean_bin_size).collect();
    for (&big, &c) in is_big.iter().zip(counts) {
        if big {
            rest_bin_cnt -= 1;
            rest_sample_cnt -= c as i64;
        }
    }
    mean_bin_size = rest_sample_cnt as f64 / rest_bin_cnt as f64;
    // One spare entry: with `max_bin == 1` LightGBM writes `lower[1]` before its loop ends.
    let mut upper = vec![f64::INFINITY; max_bin + 1];
    let mut lower = vec![f64::INFINITY; max_bin + 1];
    let mut bin_cnt = 0;
    lower[0] = distinct[0];
    let mut in_bin = 0usize;
    for i in 0..n - 1 {
        if !is_big[i] {
            rest_sample_cnt -= counts[i] as i64;
        }
        in_bin += counts[i];
        let in_bin_f = in_bin as f64;
        if is_big[i]
            || in_bin_f >= mean_bin_size
            || (is_big[i + 1] && in_bin_f >= (mean_bin_size * 0.5).max(1.0))
        {
            upper[bin_cnt] = distinct[i];
            bin_cnt += 1;
            lower[bin_cnt] = distinct[i + 1];
            if bin_cnt + 1 >= max_bin {
                break;
            }
            in_bin = 0;
            if !is_big[i] {
                rest_bin_cnt -= 1;
                mean_bin_size = rest_sample_cnt as f64 / rest_bin_cnt as f64;
            }
        }
    }
    bin_cnt += 1;
    for i in 0..bin_cnt - 1 {
        push_bound(&mut bounds, next_up((upper[i] + lower[i + 1]) / 2.0));
    }
    bounds.push(f64::INFINITY);
    bounds
}

/// Whether some bin boundary leaves at least `min_split_data` sampled rows on both sides
/// (the negation of LightGBM's `NeedFilter`).
fn can_split(count_in_bin: &[usize], total: usize, min_split_data: usize) -> bool {
    let mut left = 0;
    for &c in &count_in_bin[..count_in_bin.len() - 1] {
        left += c;
        if left >= min_split_data && total - left >= min_split_data {
            return true;
        }
    }
    false
}

/// `printf("%.17g")`, the form LightGBM writes doubles in.
pub(crate) fn format_g17(x: f64) -> String {
    if x.is_nan() {
        return "nan".to_owned();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.to_owned();
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.to_owned();
    }
    let sci = format!("{x:.16e}");
    let (mantissa, exponent) = sci.split_once('e').expect("`{:e}` has an exponent");
    let exponent: i32 = exponent.parse().expect("`{:e}` exponent is an integer");
    if (-4..17).contains(&exponent) {
        let decimals = (16 - exponent) as usize;
        let fixed = format!("{x:.decimals$}");
        trim_fraction(&fixed).to_owned()
    } else {
        let sign = if exponent < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim_fraction(mantissa), exponent.abs())
    }
}

fn trim_fraction(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

/// All features binned: one bin index per row and feature, feature-major.
#[derive(Debug, Clone)]
pub(crate) struct BinnedData {
    pub(crate) mappers: Vec<BinMapper>,
    /// `bins[f * num_rows + i]` is the bin of feature `f` in row `i`.
    bins: Vec<u16>,
    num_rows: usize,
}

impl BinnedData {
    /// Bin every feature of `data`, constructing the bins from at most `sample_cnt` rows drawn
    /// with `seed`.
    pub(crate) fn new(data: &Dataset, params: &super::GbdtParams) -> Self {
        let n = data.num_rows();
        let sample_rows: Vec<usize> = if n > params.bin_construct_sample_cnt {
            let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
            rng.set_stream(super::boosting::STREAM_BIN_SAMPLE);
            let mut rows =
                rand::seq::index::sample(&mut rng, n, params.bin_construct_sample_cnt).into_vec();
            rows.sort_unstable();
            rows
        } else {
            (0..n).collect()
        };
        // LightGBM scales the pre-filter's row limit to the sample.
        let min_split_data =
            (params.min_data_in_leaf as f64 * sample_rows.len() as f64 / n as f64) as usize;
        let mut column = Vec::with_capacity(sample_rows.len());
        let mut mappers = Vec::with_capacity(data.num_features());
        let mut bins = Vec::with_capacity(n * data.num_features());
        for f in 0..data.num_features() {
            column.clear();
            column.extend(sample_rows.iter().map(|&i| data.value(i, f)));
            let mapper = BinMapper::find(
                &column,
                params.max_bin,
                params.min_data_in_bin,
                min_split_data,
                params.use_missing,
            );
            bins.extend((0..n).map(|i| mapper.value_to_bin(data.value(i, f)) as u16));
            mappers.push(mapper);
        }
        Self {
            mappers,
            bins,
            num_rows: n,
        }
    }

    /// The bins of feature `f`, one per row.
    #[inline]
    pub(crate) fn feature_bins(&self, f: usize) -> &[u16] {
        &self.bins[f * self.num_rows..(f + 1) * self.num_rows]
    }

    /// Number of binned rows.
    #[inline]
    pub(crate) fn num_rows(&self) -> usize {
        self.num_rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g17_matches_printf() {
        assert_eq!(format_g17(0.5), "0.5");
        assert_eq!(format_g17(0.1), "0.10000000000000001");
        assert_eq!(format_g17(1e-35), "1e-35");
        assert_eq!(format_g17(1.0000000000000001e-35), "1.0000000000000001e-35");
        assert_eq!(format_g17(-123456.0), "-123456");
        assert_eq!(format_g17(1e17), "1e+17");
        assert_eq!(format_g17(0.0001), "0.0001");
    }

    #[test]
    fn tiny_bin_budgets_do_not_overflow() {
        // Negative values, zeros, positives and NaN with 2..=4 bins exercise one-bin sides.
        let sample: Vec<f64> = (0..60)
            .map(|i| match i % 4 {
                0 => -(i as f64),
                1 => 0.0,
                2 => i as f64,
                _ => f64::NAN,
            })
            .collect();
        for max_bin in 2..=4 {
            let m = BinMapper::find(&sample, max_bin, 3, 1, true);
            assert!(m.num_bins() <= max_bin, "{max_bin}: {:?}", m.upper_bounds);
            assert_eq!(m.nan_bin(), Some(m.num_bins() as u32 - 1));
        }
    }

    #[test]
    fn many_distinct_values_get_at_most_max_bin_bins() {
        let sample: Vec<f64> = (0..5000)
            .map(|i| ((i * 7919) % 5000) as f64 / 5000.0 - 0.3)
            .collect();
        for max_bin in [2, 3, 16, 255] {
            let m = BinMapper::find(&sample, max_bin, 3, 20, true);
            assert!(m.num_bins() <= max_bin);
            assert!(m.upper_bounds.windows(2).all(|w| w[0] < w[1]));
            // every value lands in the bin whose bounds enclose it
            for &x in &sample {
                let b = m.value_to_bin(x) as usize;
                assert!(x <= m.upper_bounds[b]);
                assert!(b == 0 || x > m.upper_bounds[b - 1]);
            }
        }
    }

    #[test]
    fn few_distinct_values_get_midpoint_bounds() {
        let sample: Vec<f64> = (0..30).map(|i| (i % 3) as f64 + 1.0).collect();
        let m = BinMapper::find(&sample, 255, 3, 1, true);
        // zero bin, then the midpoints 1.5 and 2.5 (just above), then +inf
        assert_eq!(m.num_bins(), 4);
        assert_eq!(m.threshold(0), ZERO_THRESHOLD);
        assert_eq!(m.threshold(1), next_up(1.5));
        assert_eq!(m.value_to_bin(1.0), 1);
        assert_eq!(m.value_to_bin(1.5), 1);
        assert_eq!(m.value_to_bin(2.0), 2);
        assert_eq!(m.value_to_bin(3.0), 3);
        assert_eq!(m.value_to_bin(f64::NAN), 0);
    }
}
