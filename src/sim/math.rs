//! Small numeric building blocks: a scalar trait with a forward-mode dual
//! number (for exact directional derivatives of the joint kinematics), the
//! smooth functions of the squared bending angle that make the kinematics
//! exact at zero bending, and 3-vector helpers for those scalars.
//!
//! The 3-vector and 3x3 helpers ([`V3`], [`M3`], [`mat_mul`], ...) exist for
//! the dual numbers: nalgebra's matrices need a scalar that implements its
//! `RealField`/`SimdComplexField` traits, which [`Dual`] and [`HyperDual`]
//! do not. They serve the code that is generic over [`Real`] (the joint
//! kinematics of `kinematics.rs`, the paper formulation's chain), which runs
//! in `f64` too, so that its `f64` value is the dual's value part bit for
//! bit. Code that is `f64` only uses nalgebra (`Vector3::cross`, `dot`,
//! `cross_matrix`, `Matrix3` products) instead.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A real scalar: `f64` or a [`Dual`].
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// A constant.
    fn c(v: f64) -> Self;
    /// The value part.
    fn re(self) -> f64;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn sqrt(self) -> Self;
    /// (sin, cos) together (one evaluation where the scalar allows).
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
}

impl Real for f64 {
    #[inline]
    fn c(v: f64) -> Self {
        v
    }
    #[inline]
    fn re(self) -> f64 {
        self
    }
    #[inline]
    fn sin(self) -> Self {
        f64::sin(self)
    }
    #[inline]
    fn cos(self) -> Self {
        f64::cos(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
}

/// Forward-mode dual number `a + b ε`, ε² = 0: evaluating a function at
/// `x + ẋ ε` gives its value and its derivative along ẋ, exactly.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Dual {
    /// Value.
    pub a: f64,
    /// Derivative part.
    pub b: f64,
}

impl Dual {
    pub const fn new(a: f64, b: f64) -> Self {
        Self { a, b }
    }
}

impl Add for Dual {
    type Output = Dual;
    #[inline]
    fn add(self, o: Dual) -> Dual {
        Dual::new(self.a + o.a, self.b + o.b)
    }
}
impl Sub for Dual {
    type Output = Dual;
    #[inline]
    fn sub(self, o: Dual) -> Dual {
        Dual::new(self.a - o.a, self.b - o.b)
    }
}
impl Mul for Dual {
    type Output = Dual;
    #[inline]
    fn mul(self, o: Dual) -> Dual {
        Dual::new(self.a * o.a, self.a * o.b + self.b * o.a)
    }
}
impl Div for Dual {
    type Output = Dual;
    #[inline]
    fn div(self, o: Dual) -> Dual {
        let q = self.a / o.a;
        Dual::new(q, (self.b - q * o.b) / o.a)
    }
}
impl Neg for Dual {
    type Output = Dual;
    #[inline]
    fn neg(self) -> Dual {
        Dual::new(-self.a, -self.b)
    }
}

impl Real for Dual {
    #[inline]
    fn c(v: f64) -> Self {
        Dual::new(v, 0.0)
    }
    #[inline]
    fn re(self) -> f64 {
        self.a
    }
    #[inline]
    fn sin(self) -> Self {
        Dual::new(self.a.sin(), self.b * self.a.cos())
    }
    #[inline]
    fn cos(self) -> Self {
        Dual::new(self.a.cos(), -self.b * self.a.sin())
    }
    #[inline]
    fn sqrt(self) -> Self {
        let r = self.a.sqrt();
        Dual::new(r, self.b / (2.0 * r))
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.a.sin_cos();
        (Dual::new(s, self.b * c), Dual::new(c, -self.b * s))
    }
}

/// Hyper-dual number `a + b1 ε1 + b2 ε2 + c ε1ε2` (ε1² = ε2² = 0): seeded
/// with b1 = b2 = ẋ, its `c` part is the second directional derivative
/// ẋᵀ (∂²f/∂x²) ẋ, exactly.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HyperDual {
    pub a: f64,
    pub b1: f64,
    pub b2: f64,
    pub c: f64,
}

impl HyperDual {
    pub const fn new(a: f64, b1: f64, b2: f64, c: f64) -> Self {
        Self { a, b1, b2, c }
    }
    /// Apply a scalar function with value f, first derivative d1, second d2.
    #[inline]
    fn chain(self, f: f64, d1: f64, d2: f64) -> Self {
        Self::new(
            f,
            d1 * self.b1,
            d1 * self.b2,
            d1 * self.c + d2 * self.b1 * self.b2,
        )
    }
}

impl Add for HyperDual {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Self::new(self.a + o.a, self.b1 + o.b1, self.b2 + o.b2, self.c + o.c)
    }
}
impl Sub for HyperDual {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Self::new(self.a - o.a, self.b1 - o.b1, self.b2 - o.b2, self.c - o.c)
    }
}
impl Mul for HyperDual {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.a * o.a,
            self.a * o.b1 + self.b1 * o.a,
            self.a * o.b2 + self.b2 * o.a,
            self.a * o.c + self.b1 * o.b2 + self.b2 * o.b1 + self.c * o.a,
        )
    }
}
impl Div for HyperDual {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let a = o.a;
        self * o.chain(1.0 / a, -1.0 / (a * a), 2.0 / (a * a * a))
    }
}
impl Neg for HyperDual {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Self::new(-self.a, -self.b1, -self.b2, -self.c)
    }
}

impl Real for HyperDual {
    #[inline]
    fn c(v: f64) -> Self {
        Self::new(v, 0.0, 0.0, 0.0)
    }
    #[inline]
    fn re(self) -> f64 {
        self.a
    }
    #[inline]
    fn sin(self) -> Self {
        let (s, c) = self.a.sin_cos();
        self.chain(s, c, -s)
    }
    #[inline]
    fn cos(self) -> Self {
        let (s, c) = self.a.sin_cos();
        self.chain(c, -s, -c)
    }
    #[inline]
    fn sqrt(self) -> Self {
        let r = self.a.sqrt();
        self.chain(r, 0.5 / r, -0.25 / (r * self.a))
    }
}

/// Below this squared angle (rad²) the functions of θ² use their Taylor series
/// (five terms: truncation error below 1e-18, and no 0/0 at θ = 0).
const SERIES_BELOW: f64 = 1e-2;

#[inline]
fn poly<T: Real>(s: T, coeffs: &[f64]) -> T {
    let mut acc = T::c(coeffs[coeffs.len() - 1]);
    for &c in coeffs[..coeffs.len() - 1].iter().rev() {
        acc = acc * s + T::c(c);
    }
    acc
}

/// The smooth functions of s = θ² used by the segment kinematics.
#[derive(Clone, Copy, Debug)]
pub struct AngleFns<T> {
    /// sin θ / θ
    pub a: T,
    /// (1 - cos θ) / θ²
    pub b: T,
    /// (θ - sin θ) / θ³
    pub c: T,
    /// sin(θ/2) / θ
    pub k: T,
    /// d k / d s
    pub dk: T,
    /// cos(θ/2)
    pub h: T,
}

/// Evaluate [`AngleFns`] at s = θ² ≥ 0, exactly and smoothly through s = 0.
pub fn angle_fns<T: Real>(s: T) -> AngleFns<T> {
    if s.re() < SERIES_BELOW {
        AngleFns {
            a: poly(
                s,
                &[1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0],
            ),
            b: poly(
                s,
                &[
                    0.5,
                    -1.0 / 24.0,
                    1.0 / 720.0,
                    -1.0 / 40320.0,
                    1.0 / 3628800.0,
                ],
            ),
            c: poly(
                s,
                &[
                    1.0 / 6.0,
                    -1.0 / 120.0,
                    1.0 / 5040.0,
                    -1.0 / 362880.0,
                    1.0 / 39916800.0,
                ],
            ),
            k: poly(
                s,
                &[
                    0.5,
                    -1.0 / 48.0,
                    1.0 / 3840.0,
                    -1.0 / 645120.0,
                    1.0 / 185794560.0,
                ],
            ),
            dk: poly(
                s,
                &[
                    -1.0 / 48.0,
                    2.0 / 3840.0,
                    -3.0 / 645120.0,
                    4.0 / 185794560.0,
                ],
            ),
            h: poly(
                s,
                &[
                    1.0,
                    -1.0 / 8.0,
                    1.0 / 384.0,
                    -1.0 / 46080.0,
                    1.0 / 10321920.0,
                ],
            ),
        }
    } else {
        // One sin/cos of θ/2 and one division: sin θ = 2 sin(θ/2) cos(θ/2),
        // 1 − cos θ = 2 sin²(θ/2).
        let th = s.sqrt();
        let (sh, ch) = (th * T::c(0.5)).sin_cos();
        let sn = T::c(2.0) * sh * ch;
        let inv = T::c(1.0) / th;
        let inv2 = inv * inv;
        let inv3 = inv2 * inv;
        AngleFns {
            a: sn * inv,
            b: T::c(2.0) * sh * sh * inv2,
            c: (th - sn) * inv3,
            k: sh * inv,
            dk: (th * ch * T::c(0.5) - sh) * inv3 * T::c(0.5),
            h: ch,
        }
    }
}

/// θ / sinc(θ/2) · ½ = (θ/2) / sin(θ/2): the ratio arc length / chord.
pub fn arc_over_chord(theta: f64) -> f64 {
    let s = theta * theta;
    1.0 / (2.0 * angle_fns(s).k)
}

/// A 3-vector of any scalar.
pub type V3<T> = [T; 3];
/// A row-major 3x3 matrix of any scalar.
pub type M3<T> = [[T; 3]; 3];

#[inline]
pub fn mat_vec<T: Real>(m: &M3<T>, v: V3<T>) -> V3<T> {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

#[inline]
pub fn mat_t_vec<T: Real>(m: &M3<T>, v: V3<T>) -> V3<T> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

#[inline]
pub fn mat_mul<T: Real>(a: &M3<T>, b: &M3<T>) -> M3<T> {
    let mut r = [[T::c(0.0); 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, e) in row.iter_mut().enumerate() {
            *e = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series branch and the exact branch must agree at the switch
    /// (s = 1e-2), to well below the 1e-12 we need for energy conservation.
    #[test]
    fn series_and_exact_agree_at_switch() {
        let below = angle_fns(SERIES_BELOW * (1.0 - 1e-12));
        let above = angle_fns(SERIES_BELOW * (1.0 + 1e-12));
        for (x, y) in [
            (below.a, above.a),
            (below.b, above.b),
            (below.c, above.c),
            (below.k, above.k),
            (below.dk, above.dk),
            (below.h, above.h),
        ] {
            assert!((x - y).abs() < 1e-13, "{x} vs {y}");
        }
    }

    /// dk is the derivative of k: check against a central difference at
    /// several angles (truncation error ~1e-10 with step 1e-5).
    #[test]
    fn dk_is_derivative_of_k() {
        for s in [1e-4f64, 5e-3, 0.02, 0.5, 2.0] {
            let e = 1e-5 * s.max(1e-3);
            let fd = (angle_fns(s + e).k - angle_fns(s - e).k) / (2.0 * e);
            assert!((fd - angle_fns(s).dk).abs() < 1e-8, "s={s}");
        }
    }

    /// A dual number's derivative part equals the analytic derivative.
    #[test]
    fn dual_derivative_of_k() {
        let s = 0.3;
        let d = angle_fns(Dual::new(s, 1.0));
        assert!((d.k.b - angle_fns(s).dk).abs() < 1e-14);
    }
}
