//! Restarted GMRES (Saad & Schultz 1986) for a linear operator given only as
//! a product `y = A x`: the matrix-free linear solve of the static
//! equilibrium's Newton steps. Memory is `(restart + 1) · n` numbers for the
//! Krylov basis, so it stays linear in the dimension n for a fixed restart.

/// How a GMRES solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmresOutcome {
    /// Products with A taken.
    pub iterations: usize,
    /// Final residual ‖b − A x‖₂ / ‖b‖₂ as estimated by the Givens recurrence
    /// (0 when b = 0; NaN when A gave a non-finite product).
    pub relative_residual: f64,
    /// Whether the relative residual reached the requested tolerance.
    pub converged: bool,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Solve `A x = b` from `x = 0` by GMRES restarted every `restart` products,
/// stopping at a relative residual of `rtol` or after `max_iter` products.
/// `apply(x, y)` must write `A x` into `y`. Gram-Schmidt is run twice per
/// new basis vector (classical Gram-Schmidt with reorthogonalisation), which
/// keeps the basis orthogonal to rounding for the few tens of vectors used.
pub fn gmres(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    b: &[f64],
    x: &mut [f64],
    restart: usize,
    max_iter: usize,
    rtol: f64,
) -> GmresOutcome {
    let n = b.len();
    x.iter_mut().for_each(|v| *v = 0.0);
    let bnorm = norm(b);
    if bnorm == 0.0 {
        return GmresOutcome {
            iterations: 0,
            relative_residual: 0.0,
            converged: true,
        };
    }
    let m = restart.clamp(1, n.max(1));
    let mut basis: Vec<Vec<f64>> = vec![vec![0.0; n]; m + 1];
    // Hessenberg matrix by columns: h[j] has j + 2 entries.
    let mut h: Vec<Vec<f64>> = vec![vec![0.0; m + 1]; m];
    let mut cs = vec![0.0; m];
    let mut sn = vec![0.0; m];
    let mut g = vec![0.0; m + 1];
    let mut w = vec![0.0; n];
    let mut r = b.to_vec();
    let mut total = 0;
    let mut rel;
    loop {
        if total > 0 {
            // Restart: the true residual of the current x.
            apply(x, &mut w);
            total += 1;
            for i in 0..n {
                r[i] = b[i] - w[i];
            }
        }
        let beta = norm(&r);
        if !beta.is_finite() {
            return GmresOutcome {
                iterations: total,
                relative_residual: f64::NAN,
                converged: false,
            };
        }
        rel = beta / bnorm;
        if rel <= rtol || total >= max_iter {
            return GmresOutcome {
                iterations: total,
                relative_residual: rel,
                converged: rel <= rtol,
            };
        }
        for i in 0..n {
            basis[0][i] = r[i] / beta;
        }
        g.iter_mut().for_each(|v| *v = 0.0);
        g[0] = beta;
        let mut k = 0;
        for j in 0..m {
            apply(&basis[j], &mut w);
            total += 1;
            let wnorm0 = norm(&w);
            if !wnorm0.is_finite() {
                return GmresOutcome {
                    iterations: total,
                    relative_residual: f64::NAN,
                    converged: false,
                };
            }
            let col = &mut h[j];
            col.iter_mut().for_each(|v| *v = 0.0);
            for _pass in 0..2 {
                for i in 0..=j {
                    let c = dot(&w, &basis[i]);
                    col[i] += c;
                    for (wl, vl) in w.iter_mut().zip(&basis[i]) {
                        *wl -= c * vl;
                    }
                }
            }
            let hn = norm(&w);
            col[j + 1] = hn;
            // Earlier rotations, then a new one that zeroes h[j+1][j].
            for i in 0..j {
                let (a, c) = (col[i], col[i + 1]);
                col[i] = cs[i] * a + sn[i] * c;
                col[i + 1] = -sn[i] * a + cs[i] * c;
            }
            let (a, c) = (col[j], col[j + 1]);
            let d = a.hypot(c);
            if d == 0.0 {
                // A maps the new direction to zero: A is singular on the
                // Krylov space; keep the solution built so far.
                k = j;
                break;
            }
            cs[j] = a / d;
            sn[j] = c / d;
            col[j] = d;
            col[j + 1] = 0.0;
            g[j + 1] = -sn[j] * g[j];
            g[j] *= cs[j];
            k = j + 1;
            rel = g[j + 1].abs() / bnorm;
            // Happy breakdown: the Krylov space is invariant, x is exact in it.
            let breakdown = hn <= 1e-14 * wnorm0;
            if rel <= rtol || total >= max_iter || breakdown {
                break;
            }
            for i in 0..n {
                basis[j + 1][i] = w[i] / hn;
            }
        }
        // Back substitution H y = g on the first k columns, then x += V y.
        let mut y = vec![0.0; k];
        for i in (0..k).rev() {
            let mut s = g[i];
            for l in i + 1..k {
                s -= h[l][i] * y[l];
            }
            y[i] = s / h[i][i];
        }
        for (l, yl) in y.iter().enumerate() {
            for i in 0..n {
                x[i] += yl * basis[l][i];
            }
        }
        if k == 0 || rel <= rtol || total >= max_iter {
            return GmresOutcome {
                iterations: total,
                relative_residual: rel,
                converged: rel <= rtol,
            };
        }
        // The next pass restarts from the true residual r = b − A x.
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-symmetric tridiagonal system with a known solution: GMRES with
    /// a full basis reaches the requested relative residual 1e-12, and the
    /// solution matches the reference x* = (1, 2, .., n) within 1e-9
    /// (the system's condition number is below 10).
    #[test]
    fn solves_a_nonsymmetric_system() {
        let n = 40;
        let apply = |x: &[f64], y: &mut [f64]| {
            for i in 0..n {
                let mut s = 4.0 * x[i];
                if i > 0 {
                    s -= 1.5 * x[i - 1];
                }
                if i + 1 < n {
                    s += 0.7 * x[i + 1];
                }
                y[i] = s;
            }
        };
        let xs: Vec<f64> = (1..=n).map(|i| i as f64).collect();
        let mut b = vec![0.0; n];
        apply(&xs, &mut b);
        let mut x = vec![0.0; n];
        let out = gmres(apply, &b, &mut x, n, 200, 1e-12);
        assert!(out.converged, "{out:?}");
        for i in 0..n {
            assert!((x[i] - xs[i]).abs() < 1e-9, "x[{i}] = {}", x[i]);
        }
    }

    /// With a basis of 5 vectors the same system still converges by
    /// restarting (reference as above, tolerance 1e-9), and the count of
    /// products exceeds one restart cycle.
    #[test]
    fn restarts_converge() {
        let n = 60;
        let apply = |x: &[f64], y: &mut [f64]| {
            for i in 0..n {
                let mut s = 3.0 * x[i];
                if i > 0 {
                    s -= x[i - 1];
                }
                if i + 1 < n {
                    s -= 0.5 * x[i + 1];
                }
                y[i] = s;
            }
        };
        let xs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let mut b = vec![0.0; n];
        apply(&xs, &mut b);
        let mut x = vec![0.0; n];
        let out = gmres(apply, &b, &mut x, 5, 2000, 1e-12);
        assert!(out.converged && out.iterations > 5, "{out:?}");
        for i in 0..n {
            assert!((x[i] - xs[i]).abs() < 1e-9, "x[{i}] = {}", x[i]);
        }
    }

    /// A non-finite product ends the solve as not converged with a NaN
    /// residual (no panic, no loop).
    #[test]
    fn non_finite_product_is_reported() {
        let b = vec![1.0; 4];
        let mut x = vec![0.0; 4];
        let out = gmres(|_, y| y.fill(f64::NAN), &b, &mut x, 4, 10, 1e-10);
        assert!(!out.converged && out.relative_residual.is_nan(), "{out:?}");
    }
}
