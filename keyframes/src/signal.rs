//! Signal processing for the saliency pipeline: second differences, a zero-phase Butterworth low-pass,
//! local maxima and normalised correlation.

/// Second difference of a sampled signal at rate `fps` (units/s²): central inside, the neighbour's value at the
/// two ends (a one-sided second difference there would amplify the first/last sample's noise).
pub fn second_difference(x: &[f64], fps: f64, out: &mut Vec<f64>) {
    out.clear();
    let n = x.len();
    if n < 3 {
        out.resize(n, 0.0);
        return;
    }
    let k = fps * fps;
    out.push(0.0);
    for t in 1..n - 1 {
        out.push((x[t + 1] - 2.0 * x[t] + x[t - 1]) * k);
    }
    out.push(out[n - 2]);
    out[0] = out[1];
}

/// Second-order Butterworth low-pass section (bilinear transform with pre-warping), direct form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b: [f64; 3],
    /// a0 = 1 implied.
    pub a: [f64; 2],
}

impl Biquad {
    /// Butterworth low-pass at `cutoff_hz` for sampling rate `fps`. `None` when the cutoff is not below Nyquist.
    pub fn butterworth_lowpass(cutoff_hz: f64, fps: f64) -> Option<Biquad> {
        if cutoff_hz.is_nan() || cutoff_hz <= 0.0 || cutoff_hz >= 0.5 * fps {
            return None;
        }
        let k = (std::f64::consts::PI * cutoff_hz / fps).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        Some(Biquad {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
        })
    }

    /// Run forward over `x` in place, starting in the steady state for a constant input equal to `x[0]`
    /// (so a signal that starts away from zero causes no start-up transient).
    fn run(&self, x: &mut [f64]) {
        let Some(&x0) = x.first() else { return };
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        // Steady state of DF-II-T for x = y = 1 (unit DC gain).
        let mut z2 = (b2 - a2) * x0;
        let mut z1 = (b1 - a1) * x0 + z2;
        for v in x.iter_mut() {
            let xi = *v;
            let y = b0 * xi + z1;
            z1 = b1 * xi - a1 * y + z2;
            z2 = b2 * xi - a2 * y;
            *v = y;
        }
    }
}

/// Zero-phase low-pass: forward and backward passes of `order/2` Butterworth sections (order rounded up to even;
/// the forward-backward pass doubles the effective order and cancels the phase). The ends are padded by odd
/// reflection over `3 × (order + 1)` samples, as `scipy.signal.filtfilt` does, so the edges carry no step.
/// A cutoff at or above Nyquist returns the input unchanged.
pub fn lowpass_zero_phase(x: &[f64], cutoff_hz: f64, fps: f64, order: usize, out: &mut Vec<f64>) {
    out.clear();
    let n = x.len();
    let Some(sec) = Biquad::butterworth_lowpass(cutoff_hz, fps) else {
        out.extend_from_slice(x);
        return;
    };
    if n < 2 {
        out.extend_from_slice(x);
        return;
    }
    let sections = order.div_ceil(2).max(1);
    let pad = (3 * (2 * sections + 1)).min(n - 1);
    let mut buf = Vec::with_capacity(n + 2 * pad);
    for i in (1..=pad).rev() {
        buf.push(2.0 * x[0] - x[i]);
    }
    buf.extend_from_slice(x);
    for i in 1..=pad {
        buf.push(2.0 * x[n - 1] - x[n - 1 - i]);
    }
    for _ in 0..sections {
        sec.run(&mut buf);
    }
    buf.reverse();
    for _ in 0..sections {
        sec.run(&mut buf);
    }
    buf.reverse();
    out.extend_from_slice(&buf[pad..pad + n]);
}

/// Indices `t` (excluding the first and last sample) where `x[t]` is the maximum of `x[t-w ..= t+w]`
/// (clipped to the signal), strictly greater than everything before it in the window and at least everything
/// after it (so a plateau yields its first sample once), and at least `min_value`.
pub fn local_maxima(x: &[f64], half_width: usize, min_value: f64) -> Vec<usize> {
    let n = x.len();
    let mut out = Vec::new();
    if n < 3 {
        return out;
    }
    for t in 1..n - 1 {
        let v = x[t];
        if v < min_value {
            continue;
        }
        let lo = t.saturating_sub(half_width);
        let hi = (t + half_width).min(n - 1);
        if x[lo..t].iter().all(|&u| u < v) && x[t + 1..=hi].iter().all(|&u| u <= v) {
            out.push(t);
        }
    }
    out
}

/// Pearson correlation of `a` and `b` (same length); 0 when either is constant.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 2 {
        return 0.0;
    }
    let ma = a[..n].iter().sum::<f64>() / n as f64;
    let mb = b[..n].iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (da, db) = (a[i] - ma, b[i] - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    let d = (saa * sbb).sqrt();
    if d <= 1e-12 * (n as f64) {
        0.0
    } else {
        sab / d
    }
}

/// Correlation of `x[i]` with `y[i + lag]` over the overlap inside `x, y` (equal lengths), `lag` may be negative.
pub fn lagged_correlation(x: &[f64], y: &[f64], lag: isize) -> f64 {
    let n = x.len().min(y.len()) as isize;
    if lag.abs() >= n - 1 {
        return 0.0;
    }
    if lag >= 0 {
        let l = lag as usize;
        correlation(&x[..n as usize - l], &y[l..n as usize])
    } else {
        let l = (-lag) as usize;
        correlation(&x[l..n as usize], &y[..n as usize - l])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_difference_of_a_parabola_is_its_constant_curvature() {
        let fps = 50.0;
        let x: Vec<f64> = (0..20).map(|i| 1.5 * (i as f64 / fps).powi(2)).collect();
        let mut d = Vec::new();
        second_difference(&x, fps, &mut d);
        assert!(d.iter().all(|v| (v - 3.0).abs() < 1e-6), "{d:?}");
    }

    #[test]
    fn lowpass_keeps_a_constant_and_removes_a_high_frequency() {
        let fps = 50.0;
        let x: Vec<f64> = (0..500)
            .map(|i| 2.0 + (2.0 * std::f64::consts::PI * 15.0 * i as f64 / fps).sin())
            .collect();
        let mut y = Vec::new();
        lowpass_zero_phase(&x, 2.0, fps, 2, &mut y);
        assert_eq!(y.len(), x.len());
        // Away from the ends, where the start-up transient of the padded edges has died out.
        for v in &y[50..450] {
            assert!((v - 2.0).abs() < 0.02, "{v}");
        }
    }

    #[test]
    fn lowpass_is_zero_phase_so_a_symmetric_bump_keeps_its_peak_time() {
        let fps = 50.0;
        let x: Vec<f64> = (0..201)
            .map(|i| (-((i as f64 - 80.0) / 6.0).powi(2)).exp())
            .collect();
        let mut y = Vec::new();
        lowpass_zero_phase(&x, 3.0, fps, 4, &mut y);
        let arg = y
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i);
        assert_eq!(arg, Some(80));
    }

    #[test]
    fn local_maxima_respect_the_neighbourhood_and_plateaus() {
        let x = [0.0, 1.0, 0.0, 0.5, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0];
        assert_eq!(local_maxima(&x, 1, 0.0), vec![1, 3, 6]);
        // With a wider neighbourhood the small bump at 3 loses to 1.
        assert_eq!(local_maxima(&x, 2, 0.0), vec![1, 6]);
    }

    #[test]
    fn lagged_correlation_finds_a_half_period_shift() {
        let x: Vec<f64> = (0..200).map(|i| (i as f64 * 0.2).sin()).collect();
        let y: Vec<f64> = (0..200).map(|i| ((i as f64 - 10.0) * 0.2).sin()).collect();
        assert!(lagged_correlation(&x, &y, 10) > 0.999);
        assert!(lagged_correlation(&x, &y, 0) < 0.0);
    }
}
