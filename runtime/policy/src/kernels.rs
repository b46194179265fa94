//! Numeric kernels: matrix-vector products over f32 / bf16 / f16 weights with f32 accumulation, and activations.
//!
//! The code is plain Rust written so that LLVM vectorises it (fixed-width lane arrays, no reductions across
//! lanes inside loops). On x86-64 a second copy of the same code is compiled with AVX2+FMA enabled and
//! selected at load time by CPU feature detection; on aarch64 the baseline (NEON, FMA) build is used. Nothing
//! depends on `-C target-cpu`.

/// How a dense layer stores its weights. Reduced precision is only ever chosen by the policy's config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightPrecision {
    /// Weights as exported: f32, exact.
    F32,
    /// bfloat16 storage (8-bit mantissa), f32 accumulation.
    Bf16,
    /// IEEE binary16 storage (11-bit mantissa), f32 accumulation.
    F16,
}

impl WeightPrecision {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "f32" => Some(Self::F32),
            "bf16" => Some(Self::Bf16),
            "f16" => Some(Self::F16),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
            Self::F16 => "f16",
        }
    }
    pub fn bytes(self) -> usize {
        match self {
            Self::F32 => 4,
            _ => 2,
        }
    }
}

/// The instruction-set variant of the kernels chosen for this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Baseline build of the target (SSE2 on x86-64, NEON with FMA on aarch64).
    Portable,
    /// x86-64 with AVX2, FMA and F16C, detected at run time.
    Avx2Fma,
}

impl Isa {
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
                && std::is_x86_feature_detected!("f16c")
            {
                return Isa::Avx2Fma;
            }
        }
        Isa::Portable
    }
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => {
                if cfg!(target_arch = "aarch64") {
                    "aarch64-neon-fma"
                } else {
                    "portable"
                }
            }
            Isa::Avx2Fma => "x86_64-avx2-fma-f16c",
        }
    }
}

/// aarch64 has FMA in its baseline, so the portable build fuses there.
const PORTABLE_FMA: bool = cfg!(target_arch = "aarch64");

trait Elem: Copy {
    fn f(self) -> f32;
}
impl Elem for f32 {
    #[inline(always)]
    fn f(self) -> f32 {
        self
    }
}
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
struct Bf16(u16);
impl Elem for Bf16 {
    #[inline(always)]
    fn f(self) -> f32 {
        f32::from_bits((self.0 as u32) << 16)
    }
}
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
struct F16(u16);
impl Elem for F16 {
    /// Branch-free binary16 → f32 for finite values (the loader refuses anything else): move exponent and
    /// mantissa into f32 position and rebias by multiplying with 2^112, which also normalises subnormals.
    #[inline(always)]
    fn f(self) -> f32 {
        let h = self.0 as u32;
        let mag = f32::from_bits((h & 0x7fff) << 13) * f32::from_bits(0x7780_0000); // 2^112
        f32::from_bits(mag.to_bits() | ((h & 0x8000) << 16))
    }
}

fn to_bf16(x: f32) -> Bf16 {
    // Round to nearest even on the dropped 16 bits.
    let b = x.to_bits();
    let round = 0x7fff + ((b >> 16) & 1);
    Bf16((b.wrapping_add(round) >> 16) as u16)
}

fn to_f16(x: f32) -> Option<F16> {
    // Round to nearest even; values beyond the f16 range are refused rather than saturated.
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let a = x.abs();
    if a == 0.0 {
        return Some(F16(sign));
    }
    if a >= 65520.0 {
        return None;
    }
    let e = ((a.to_bits() >> 23) as i32) - 127;
    if e < -14 {
        // Subnormal: units of 2^-24.
        let q = (a as f64 * (1u64 << 24) as f64).round_ties_even() as u16;
        return Some(F16(sign | q));
    }
    let m = a.to_bits() & 0x7f_ffff;
    let mut h = (((e + 15) as u32) << 10) | (m >> 13);
    let rest = m & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && (h & 1) == 1) {
        h += 1;
    }
    Some(F16(sign | h as u16))
}

#[derive(Debug, Clone)]
enum Store {
    F32(Vec<f32>),
    Bf16(Vec<Bf16>),
    F16(Vec<F16>),
}

/// A dense weight matrix `[rows][cols]` (output-major, so each output is one contiguous dot product).
#[derive(Debug, Clone)]
pub struct DenseWeights {
    rows: usize,
    cols: usize,
    store: Store,
    isa: Isa,
}

impl DenseWeights {
    /// Builds from row-major f32 weights; `Err(index)` names the first weight f16 cannot represent.
    pub fn new(
        rows: usize,
        cols: usize,
        w: Vec<f32>,
        precision: WeightPrecision,
        isa: Isa,
    ) -> Result<Self, usize> {
        debug_assert_eq!(w.len(), rows * cols);
        let store = match precision {
            WeightPrecision::F32 => Store::F32(w),
            WeightPrecision::Bf16 => Store::Bf16(w.iter().map(|&x| to_bf16(x)).collect()),
            WeightPrecision::F16 => {
                let mut v = Vec::with_capacity(w.len());
                for (i, &x) in w.iter().enumerate() {
                    v.push(to_f16(x).ok_or(i)?);
                }
                Store::F16(v)
            }
        };
        Ok(DenseWeights {
            rows,
            cols,
            store,
            isa,
        })
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn precision(&self) -> WeightPrecision {
        match self.store {
            Store::F32(_) => WeightPrecision::F32,
            Store::Bf16(_) => WeightPrecision::Bf16,
            Store::F16(_) => WeightPrecision::F16,
        }
    }
    pub fn isa(&self) -> Isa {
        self.isa
    }
    pub fn bytes(&self) -> usize {
        self.rows * self.cols * self.precision().bytes()
    }

    /// `y = W x (+ bias)`.
    #[inline]
    pub fn gemv(&self, x: &[f32], bias: Option<&[f32]>, y: &mut [f32]) {
        assert!(x.len() >= self.cols && y.len() >= self.rows);
        match &self.store {
            Store::F32(w) => dispatch(self.isa, w, self.rows, self.cols, x, bias, y),
            Store::Bf16(w) => dispatch(self.isa, w, self.rows, self.cols, x, bias, y),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx2Fma` is only produced by `Isa::detect` after the CPU reported AVX2, FMA and F16C.
            Store::F16(w) if self.isa == Isa::Avx2Fma => unsafe {
                gemv_f16_f16c(w, self.rows, self.cols, x, bias, y)
            },
            Store::F16(w) => dispatch(self.isa, w, self.rows, self.cols, x, bias, y),
        }
    }
}

#[inline(always)]
fn dispatch<T: Elem>(
    isa: Isa,
    w: &[T],
    rows: usize,
    cols: usize,
    x: &[f32],
    bias: Option<&[f32]>,
    y: &mut [f32],
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` is only produced by `Isa::detect` after the CPU reported AVX2 and FMA.
        Isa::Avx2Fma => unsafe { gemv_avx2(w, rows, cols, x, bias, y) },
        _ => gemv_core::<T, PORTABLE_FMA>(w, rows, cols, x, bias, y),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gemv_avx2<T: Elem>(
    w: &[T],
    rows: usize,
    cols: usize,
    x: &[f32],
    bias: Option<&[f32]>,
    y: &mut [f32],
) {
    gemv_core::<T, true>(w, rows, cols, x, bias, y)
}

/// binary16 weights with the hardware conversion (`vcvtph2ps`), which LLVM does not derive from portable code.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn gemv_f16_f16c(
    w: &[F16],
    rows: usize,
    cols: usize,
    x: &[f32],
    bias: Option<&[f32]>,
    y: &mut [f32],
) {
    use std::arch::x86_64::*;
    let full = cols / 8 * 8;
    let x = &x[..cols];
    let w = &w[..rows * cols];
    let hsum8 = |v: __m256| -> f32 {
        let mut a = [0.0f32; 8];
        // SAFETY: `a` has room for 8 floats.
        unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) };
        ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
    };
    let mut r = 0;
    while r < rows {
        let nr = (rows - r).min(4);
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut c = 0;
        while c < full {
            // SAFETY: c + 8 <= cols, so the 8 floats of x and the 8 halves of each row r + j (< rows) are in bounds.
            unsafe {
                let xv = _mm256_loadu_ps(x.as_ptr().add(c));
                for (j, a) in acc.iter_mut().enumerate().take(nr) {
                    let h = _mm_loadu_si128(w.as_ptr().add((r + j) * cols + c) as *const __m128i);
                    *a = _mm256_fmadd_ps(_mm256_cvtph_ps(h), xv, *a);
                }
            }
            c += 8;
        }
        for j in 0..nr {
            let row = &w[(r + j) * cols..(r + j + 1) * cols];
            let mut s = hsum8(acc[j]);
            for k in full..cols {
                s = row[k].f().mul_add(x[k], s);
            }
            y[r + j] = s + bias.map_or(0.0, |b| b[r + j]);
        }
        r += nr;
    }
}

const L: usize = 16;

#[inline(always)]
fn madd<const FMA: bool>(acc: f32, a: f32, b: f32) -> f32 {
    if FMA {
        a.mul_add(b, acc)
    } else {
        acc + a * b
    }
}

#[inline(always)]
fn hsum(a: &[f32; L]) -> f32 {
    let mut s = [0.0f32; 8];
    for k in 0..8 {
        s[k] = a[k] + a[k + 8];
    }
    let t = [s[0] + s[4], s[1] + s[5], s[2] + s[6], s[3] + s[7]];
    (t[0] + t[2]) + (t[1] + t[3])
}

/// Four output rows at a time share each load of `x`; lanes accumulate independently so the compiler keeps
/// them in vector registers.
#[inline(always)]
fn gemv_core<T: Elem, const FMA: bool>(
    w: &[T],
    rows: usize,
    cols: usize,
    x: &[f32],
    bias: Option<&[f32]>,
    y: &mut [f32],
) {
    let full = cols / L * L;
    let x = &x[..cols];
    let mut r = 0;
    while r + 4 <= rows {
        let w0 = &w[r * cols..(r + 1) * cols];
        let w1 = &w[(r + 1) * cols..(r + 2) * cols];
        let w2 = &w[(r + 2) * cols..(r + 3) * cols];
        let w3 = &w[(r + 3) * cols..(r + 4) * cols];
        let (mut a0, mut a1, mut a2, mut a3) = ([0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L]);
        for ((((xc, c0), c1), c2), c3) in x[..full]
            .chunks_exact(L)
            .zip(w0[..full].chunks_exact(L))
            .zip(w1[..full].chunks_exact(L))
            .zip(w2[..full].chunks_exact(L))
            .zip(w3[..full].chunks_exact(L))
        {
            for k in 0..L {
                a0[k] = madd::<FMA>(a0[k], c0[k].f(), xc[k]);
                a1[k] = madd::<FMA>(a1[k], c1[k].f(), xc[k]);
                a2[k] = madd::<FMA>(a2[k], c2[k].f(), xc[k]);
                a3[k] = madd::<FMA>(a3[k], c3[k].f(), xc[k]);
            }
        }
        let mut s = [hsum(&a0), hsum(&a1), hsum(&a2), hsum(&a3)];
        for k in full..cols {
            s[0] = madd::<FMA>(s[0], w0[k].f(), x[k]);
            s[1] = madd::<FMA>(s[1], w1[k].f(), x[k]);
            s[2] = madd::<FMA>(s[2], w2[k].f(), x[k]);
            s[3] = madd::<FMA>(s[3], w3[k].f(), x[k]);
        }
        for j in 0..4 {
            y[r + j] = s[j] + bias.map_or(0.0, |b| b[r + j]);
        }
        r += 4;
    }
    while r < rows {
        let w0 = &w[r * cols..(r + 1) * cols];
        let mut a0 = [0.0f32; L];
        for (xc, c0) in x[..full].chunks_exact(L).zip(w0[..full].chunks_exact(L)) {
            for k in 0..L {
                a0[k] = madd::<FMA>(a0[k], c0[k].f(), xc[k]);
            }
        }
        let mut s = hsum(&a0);
        for k in full..cols {
            s = madd::<FMA>(s, w0[k].f(), x[k]);
        }
        y[r] = s + bias.map_or(0.0, |b| b[r]);
        r += 1;
    }
}

/// e^x for f32 without libm: x = n·ln2 + r with |r| ≤ ln2/2, e^r by its Taylor series to degree 7 (truncation
/// below 1e-8 relative), 2^n by building the exponent bits. Inputs are clamped to [-87, 88], where the result
/// stays a normal float. Written branch-free so slice loops vectorise.
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so n·LN2_HI is exact for |n| < 2^10.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Adding and subtracting 1.5·2^23 rounds to the nearest integer without a libm call.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    p * scale
}

#[inline(always)]
pub fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let t = exp_f32(-2.0 * x.abs());
    ((1.0 - t) / (1.0 + t)).copysign(x)
}

#[inline(always)]
pub fn elu_f32(x: f32, alpha: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        alpha * (exp_f32(x) - 1.0)
    }
}

/// Pointwise activations the executor fuses into layers or runs on their own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Act {
    Identity,
    Relu,
    Elu(f32),
    Tanh,
    Sigmoid,
    Clip(f32, f32),
    Sqrt,
    /// x^e for a constant exponent; e = 2 is computed as x·x (what onnxruntime's Pow does for 2).
    Pow(f32),
}

impl Act {
    #[inline]
    pub fn apply(self, y: &mut [f32]) {
        match self {
            Act::Identity => {}
            Act::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
            Act::Elu(a) => y.iter_mut().for_each(|v| *v = elu_f32(*v, a)),
            Act::Tanh => y.iter_mut().for_each(|v| *v = tanh_f32(*v)),
            Act::Sigmoid => y.iter_mut().for_each(|v| *v = sigmoid_f32(*v)),
            Act::Clip(lo, hi) => y.iter_mut().for_each(|v| *v = v.max(lo).min(hi)),
            Act::Sqrt => y.iter_mut().for_each(|v| *v = v.sqrt()),
            Act::Pow(2.0) => y.iter_mut().for_each(|v| *v *= *v),
            Act::Pow(e) => y.iter_mut().for_each(|v| *v = v.powf(e)),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Act::Identity => "identity",
            Act::Relu => "relu",
            Act::Elu(_) => "elu",
            Act::Tanh => "tanh",
            Act::Sigmoid => "sigmoid",
            Act::Clip(..) => "clip",
            Act::Sqrt => "sqrt",
            Act::Pow(_) => "pow",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_libm_to_a_few_ulp_over_the_activation_range() {
        let mut worst = 0.0f64;
        let mut x = -30.0f32;
        while x < 30.0 {
            let e = (x as f64).exp();
            let rel = ((exp_f32(x) as f64 - e) / e).abs();
            worst = worst.max(rel);
            x += 0.001_37;
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
    }

    #[test]
    fn tanh_and_sigmoid_stay_within_1e7_of_the_exact_values() {
        let mut x = -12.0f32;
        while x < 12.0 {
            assert!(
                (tanh_f32(x) as f64 - (x as f64).tanh()).abs() < 2e-7,
                "tanh({x})"
            );
            let s = 1.0 / (1.0 + (-(x as f64)).exp());
            assert!((sigmoid_f32(x) as f64 - s).abs() < 2e-7, "sigmoid({x})");
            x += 0.0031;
        }
    }

    #[test]
    fn f16_and_bf16_round_trip_matches_the_nearest_representable_value() {
        for &v in &[
            0.0f32, -0.0, 1.0, -2.5, 0.1, 1e-5, 3.0e-7, 65504.0, -1234.567,
        ] {
            let h = to_f16(v).unwrap().f();
            assert!((h - v).abs() <= v.abs() * 4.9e-4 + 6e-8, "f16 {v} -> {h}");
            let b = to_bf16(v).f();
            assert!((b - v).abs() <= v.abs() * 3.91e-3, "bf16 {v} -> {b}");
        }
        assert!(to_f16(70000.0).is_none());
        assert_eq!(to_f16(1.0).unwrap().0, 0x3c00);
        assert_eq!(to_bf16(1.0).0, 0x3f80);
    }

    #[test]
    fn gemv_variants_agree_with_a_naive_f64_product() {
        let (rows, cols) = (37, 103);
        let w: Vec<f32> = (0..rows * cols)
            .map(|i| ((i * 7919 % 1000) as f32 / 500.0 - 1.0) * 0.1)
            .collect();
        let x: Vec<f32> = (0..cols)
            .map(|i| ((i * 31 % 17) as f32 - 8.0) / 8.0)
            .collect();
        let b: Vec<f32> = (0..rows).map(|i| i as f32 * 0.01).collect();
        let exact: Vec<f64> = (0..rows)
            .map(|r| {
                (0..cols)
                    .map(|c| w[r * cols + c] as f64 * x[c] as f64)
                    .sum::<f64>()
                    + b[r] as f64
            })
            .collect();
        for isa in [Isa::Portable, Isa::detect()] {
            for (p, tol) in [
                (WeightPrecision::F32, 1e-5),
                (WeightPrecision::F16, 2e-3),
                (WeightPrecision::Bf16, 1.5e-2),
            ] {
                let d = DenseWeights::new(rows, cols, w.clone(), p, isa).unwrap();
                let mut y = vec![0.0; rows];
                d.gemv(&x, Some(&b), &mut y);
                for r in 0..rows {
                    assert!(
                        (y[r] as f64 - exact[r]).abs() < tol,
                        "{isa:?} {p:?} row {r}: {} vs {}",
                        y[r],
                        exact[r]
                    );
                }
            }
        }
    }
}
