//! The nonlinear solvers of the crate, on finite-difference Jacobians:
//!
//! - [`newton`]: Newton's method with a backtracking line search for a
//!   square system F(x) = 0 (the static equilibrium). The caller gives the
//!   Newton direction: [`dense_newton_direction`] (central-difference
//!   Jacobian and LU), or its own (a matrix-free Krylov solve).
//! - [`levenberg_marquardt`]: bounded Levenberg-Marquardt for
//!   min |y(x) − target|² (plus an optional pull towards a reference point)
//!   on a box of bounds (the inverse statics, the fits of model effects).
//!
//! Every detail the results depend on (tolerances, damping schedule,
//! difference steps) is a field of [`NewtonOptions`] or [`LmOptions`], each
//! stopping rule documented there. A leaf of `src/sim`: it imports nothing
//! of the model.

use nalgebra::{DMatrix, DVector};

/// Largest |r_k / scale_k|; infinite when any entry is not finite (a NaN
/// residual must not read as converged).
pub fn scaled_max_norm(r: &[f64], scale: &[f64]) -> f64 {
    r.iter().zip(scale).fold(0.0, |m, (x, s)| {
        let v = (x / s).abs();
        if v.is_finite() {
            m.max(v)
        } else {
            f64::INFINITY
        }
    })
}

/// A square system of equations F(x) = 0.
pub trait Equations {
    /// F(x) into `r` (as long as `x`).
    fn residual(&mut self, x: &[f64], r: &mut [f64]);
}

/// The Jacobian of F at x by central differences, column k
/// (F(x + h_k e_k) − F(x − h_k e_k)) / (2 h_k) with h_k = `step(k)` in the
/// unit of x_k: 2 residuals per column, O(n²) memory.
pub fn central_jacobian<E: Equations>(
    eqs: &mut E,
    x: &[f64],
    step: impl Fn(usize) -> f64,
) -> DMatrix<f64> {
    let n = x.len();
    let mut jac = DMatrix::zeros(n, n);
    let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
    let mut xp = x.to_vec();
    for k in 0..n {
        let h = step(k);
        let orig = xp[k];
        xp[k] = orig + h;
        eqs.residual(&xp, &mut rp);
        xp[k] = orig - h;
        eqs.residual(&xp, &mut rm);
        xp[k] = orig;
        for i in 0..n {
            jac[(i, k)] = (rp[i] - rm[i]) / (2.0 * h);
        }
    }
    jac
}

/// The Newton direction J⁻¹ r with J by [`central_jacobian`] and a dense
/// LU: O(n²) memory, O(n³) time. `None` when J is singular.
pub fn dense_newton_direction<E: Equations>(
    eqs: &mut E,
    x: &[f64],
    r: &[f64],
    step: impl Fn(usize) -> f64,
) -> Option<Vec<f64>> {
    let jac = central_jacobian(eqs, x, step);
    let rhs = DVector::from_column_slice(r);
    jac.lu().solve(&rhs).map(|dx| dx.as_slice().to_vec())
}

/// Stopping rules of [`newton`]. The merit of a point is the largest
/// residual relative to its scale ([`scaled_max_norm`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonOptions<'a> {
    /// Scale of each residual, in the residual's unit (a force scale for a
    /// force balance).
    pub scale: &'a [f64],
    /// Converged when the merit at the start of an iteration is below this
    /// (dimensionless).
    pub tolerance: f64,
    /// Converged when the step taken, max_k |α dx_k|, is below this (in the
    /// unit of x).
    pub step_tolerance: f64,
    /// Most iterations (each one Newton direction and its line search).
    pub max_iterations: usize,
    /// When the iterations run out, converged if the merit at the start of
    /// the last one was below this (dimensionless).
    pub fallback_tolerance: f64,
    /// The line search halves α from 1 until the merit falls below the
    /// iteration's; once α is below this fraction it takes the last α
    /// whatever the merit.
    pub min_step_fraction: f64,
}

/// Which rule ended a converged [`newton`] solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NewtonStop {
    /// The merit fell below [`NewtonOptions::tolerance`].
    Residual,
    /// The step fell below [`NewtonOptions::step_tolerance`].
    Step,
    /// The iterations ran out with the merit below
    /// [`NewtonOptions::fallback_tolerance`].
    Fallback,
}

/// The end of a [`newton`] solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NewtonOutcome {
    /// x is the solution.
    Converged(NewtonStop),
    /// No rule was met: the iterations run and the merit at the start of
    /// the last one.
    NotConverged { iterations: usize, residual: f64 },
}

/// Newton's method for F(x) = 0 from `x` (solved in place). Each iteration
/// evaluates F(x) and stops if the merit is below the tolerance; otherwise
/// `direction(eqs, x, r, iteration, merit)` gives dx ≈ J⁻¹ F(x) (iteration
/// from 1), and a backtracking line search takes x − α dx (see
/// [`NewtonOptions`]). An error of `direction` ends the solve.
pub fn newton<E, D, Err>(
    eqs: &mut E,
    x: &mut [f64],
    options: &NewtonOptions,
    mut direction: D,
) -> Result<NewtonOutcome, Err>
where
    E: Equations,
    D: FnMut(&mut E, &[f64], &[f64], usize, f64) -> Result<Vec<f64>, Err>,
{
    let n = x.len();
    let scale = options.scale;
    let mut r = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut base = vec![0.0; n];
    let mut last = f64::INFINITY;
    for iteration in 1..=options.max_iterations {
        eqs.residual(x, &mut r);
        let norm = scaled_max_norm(&r, scale);
        last = norm;
        if norm < options.tolerance {
            return Ok(NewtonOutcome::Converged(NewtonStop::Residual));
        }
        let dx = direction(eqs, x, &r, iteration, norm)?;
        let mut alpha = 1.0;
        base.copy_from_slice(x);
        loop {
            for k in 0..n {
                x[k] = base[k] - alpha * dx[k];
            }
            eqs.residual(x, &mut trial);
            if scaled_max_norm(&trial, scale) < norm || alpha < options.min_step_fraction {
                break;
            }
            alpha *= 0.5;
        }
        let dx_max = dx.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if dx_max * alpha < options.step_tolerance {
            return Ok(NewtonOutcome::Converged(NewtonStop::Step));
        }
    }
    if last < options.fallback_tolerance {
        return Ok(NewtonOutcome::Converged(NewtonStop::Fallback));
    }
    Ok(NewtonOutcome::NotConverged {
        iterations: options.max_iterations,
        residual: last,
    })
}

/// A least-squares problem for [`levenberg_marquardt`]: outputs y(x) fitted
/// to a target, residual r = y(x) − target.
pub trait LeastSquares {
    /// The outputs at x; `None` where they cannot be evaluated (the search
    /// takes such a trial point as worse).
    fn outputs(&mut self, x: &[f64]) -> Option<Vec<f64>>;
    /// The values the outputs are fitted to; `None` (the default): the
    /// outputs are the residuals themselves.
    fn target(&self) -> Option<&[f64]> {
        None
    }
    /// The point last passed to [`LeastSquares::outputs`] is the new
    /// iterate (the start point, or an accepted trial): for problems that
    /// start each evaluation from the last iterate's. The default does
    /// nothing.
    fn accepted(&mut self) {}
    /// The outputs at each of `xs`, in order: the difference Jacobian's
    /// points, none of which becomes the iterate. The default evaluates
    /// them one after another; a problem whose evaluations are independent
    /// of each other may run them at once, and must return what one after
    /// another would.
    fn outputs_many(&mut self, xs: &[Vec<f64>]) -> Vec<Option<Vec<f64>>> {
        xs.iter().map(|x| self.outputs(x)).collect()
    }
}

impl<F: FnMut(&[f64]) -> Option<Vec<f64>>> LeastSquares for F {
    fn outputs(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        (self)(x)
    }
}

/// A pull towards a reference point: adds weight · |x − reference|² to the
/// cost (Tikhonov regularisation), which picks the solution nearest the
/// reference where many fit equally well.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// Weight, in cost units per squared unit of x.
    pub weight: f64,
    /// The reference point (as long as x).
    pub reference: Vec<f64>,
}

/// How the damping λ of [`levenberg_marquardt`] changes. A trial step
/// solves (A + λ diag(d)) Δx = −g with A = JᵀJ (+ the prior's weight on the
/// diagonal), g the gradient of the cost over 2, and
/// d_k = max(A_kk, `min_diagonal` / scale_k²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Damping {
    /// λ of the first trial, dimensionless.
    pub initial: f64,
    /// After an accepted trial, λ ← max(`floor`, λ · accept.0 / accept.1)
    /// (a ratio, so that a factor such as 1/3 is applied exactly).
    pub accept: (f64, f64),
    /// Smallest λ after an accepted trial.
    pub floor: f64,
    /// After a trial that does not lower the cost (or whose outputs cannot
    /// be evaluated), λ ← λ · `reject`.
    pub reject: f64,
    /// After a singular damped system, λ ← λ · `singular`.
    pub singular: f64,
    /// An iteration gives up (no descent) once λ is not below this.
    pub max: f64,
    /// An iteration gives up (no descent) after this many trials.
    pub max_trials: usize,
    /// Smallest damped diagonal entry, in cost units (scaled by 1/scale_k²).
    pub min_diagonal: f64,
}

/// Stopping rules of [`levenberg_marquardt`]; a rule set to 0 never fires.
/// The cost is |r|² plus the prior's term; a move is measured as
/// max_k |Δx_k / scale_k|.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmStop {
    /// Stop before an iteration when |r|₂ (the prior left out) is below
    /// this, in the unit of the outputs.
    pub residual: f64,
    /// Stop, without evaluating it, at a trial point that moves less than
    /// this.
    pub trial_step: f64,
    /// Stop after an accepted trial that moved less than this.
    pub accepted_step: f64,
    /// Stop after an accepted trial that lowered the cost by less than this
    /// fraction of it.
    pub relative_gain: f64,
    /// Stop after an accepted trial that lowered the cost by less than
    /// this, in cost units.
    pub absolute_gain: f64,
}

/// Everything [`levenberg_marquardt`] does that its results depend on.
#[derive(Clone, Debug, PartialEq)]
pub struct LmOptions {
    /// Most iterations (each one Jacobian and its damped trials).
    pub max_iterations: usize,
    /// Forward-difference step of parameter k, as a fraction of scale_k;
    /// taken downwards where the upward step would leave the box.
    pub difference_step: f64,
    /// Divide each difference by the step as represented, (x_k + h) − x_k,
    /// instead of by h.
    pub exact_difference_step: bool,
    /// When the iterations run out, compute the Jacobian at the last
    /// iterate too (for a covariance).
    pub final_jacobian: bool,
    /// The damping schedule.
    pub damping: Damping,
    /// An optional pull towards a reference point.
    pub prior: Option<Prior>,
    /// The stopping rules.
    pub stop: LmStop,
    /// Secant updates of the Jacobian between difference Jacobians (see
    /// [`Secant`]); `None`: a difference Jacobian every iteration.
    pub secant: Option<Secant>,
}

/// Broyden's rank-one secant update of the Jacobian in
/// [`levenberg_marquardt`] (Madsen, Nielsen & Tingleff, "Methods for
/// non-linear least squares problems", 2004, §3.4): after every evaluated
/// trial point x + Δx, J ← J + (Δy − J Δx) (S⁻²Δx)ᵀ / (Δxᵀ S⁻² Δx), with S
/// the parameters' scales, so that J maps Δx to the observed change of the
/// outputs Δy. One evaluation per iteration instead of k + 1 for k
/// parameters, for expensive outputs (a simulation each).
///
/// The difference Jacobian is recomputed at the current iterate after
/// `refresh` secant iterations in a row, and whenever a stopping rule
/// fires or no trial lowers the cost with a secant Jacobian: the solve ends
/// only on a rule met with a difference Jacobian, so it ends where the
/// difference solve would, and its last Jacobian (for a covariance) is a
/// difference one. [`LmOptions::max_iterations`] counts every iteration,
/// and the last iterate gets a difference Jacobian when they run out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Secant {
    /// Secant iterations in a row before the next difference Jacobian.
    pub refresh: usize,
}

/// Which rule ended a [`levenberg_marquardt`] solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LmStopReason {
    /// [`LmStop::residual`].
    Residual,
    /// [`LmStop::trial_step`] or [`LmStop::accepted_step`].
    Step,
    /// [`LmStop::relative_gain`] or [`LmStop::absolute_gain`].
    Gain,
    /// No trial of the last iteration lowered the cost (see [`Damping`]).
    NoDescent,
    /// [`LmOptions::max_iterations`].
    Iterations,
}

/// A finished [`levenberg_marquardt`] solve.
#[derive(Clone, Debug, PartialEq)]
pub struct LmOutcome {
    /// The last iterate.
    pub x: Vec<f64>,
    /// The outputs y(x).
    pub outputs: Vec<f64>,
    /// The residuals y(x) − target.
    pub residual: Vec<f64>,
    /// |r|², the prior left out.
    pub sse: f64,
    /// The last Jacobian computed of the outputs by differences, one column
    /// per parameter: at `x`, or at the iterate before it when an accepted
    /// trial ended the solve (with [`Secant`] updates too: never a secant
    /// Jacobian).
    pub jacobian: DMatrix<f64>,
    /// Calls to [`LeastSquares::outputs`], failed ones included.
    pub evaluations: usize,
    /// Calls that returned `None`.
    pub failures: usize,
    /// Which rule ended the solve.
    pub stop: LmStopReason,
}

/// Why [`levenberg_marquardt`] has no answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LmError {
    /// The outputs at the start point could not be evaluated.
    #[error("the outputs cannot be evaluated at the start point")]
    Start,
    /// The outputs at a difference step of the Jacobian could not be
    /// evaluated.
    #[error("the outputs cannot be evaluated at the difference step of parameter {parameter}")]
    Jacobian { parameter: usize },
    /// The outputs, target or prior do not match in length.
    #[error("{what} has {got} entries, expected {expected}")]
    Shape {
        what: &'static str,
        got: usize,
        expected: usize,
    },
}

/// Bounded Levenberg-Marquardt: minimise |y(x) − target|² (plus the
/// prior's term) from `x0` on the box `bounds` (lower, upper per
/// parameter), `scale` the typical size of each parameter. Every trial
/// point is clipped to the box. The Jacobian is by forward differences
/// ([`LmOptions::difference_step`]); each iteration tries damped
/// Gauss-Newton steps until one lowers the cost ([`Damping`]); the solve
/// ends on the first rule of [`LmStop`] met, when no trial lowers the cost,
/// or when the iterations run out.
pub fn levenberg_marquardt<P: LeastSquares>(
    problem: &mut P,
    x0: &[f64],
    bounds: &[(f64, f64)],
    scale: &[f64],
    options: &LmOptions,
) -> Result<LmOutcome, LmError> {
    let k = x0.len();
    let clamp = |x: &mut [f64]| {
        for i in 0..k {
            x[i] = x[i].clamp(bounds[i].0, bounds[i].1);
        }
    };
    let mut evaluations = 0;
    let mut failures = 0;
    let mut eval = |problem: &mut P, xs: &[Vec<f64>]| {
        let ys = match xs {
            [x] => vec![problem.outputs(x)],
            _ => problem.outputs_many(xs),
        };
        evaluations += ys.len();
        failures += ys.iter().filter(|y| y.is_none()).count();
        ys
    };
    let one = |ys: Vec<Option<Vec<f64>>>| ys.into_iter().next().flatten();
    let residual_of = |problem: &P, y: &[f64]| -> Result<Vec<f64>, LmError> {
        match problem.target() {
            None => Ok(y.to_vec()),
            Some(t) if t.len() == y.len() => Ok(y.iter().zip(t).map(|(y, t)| y - t).collect()),
            Some(t) => Err(LmError::Shape {
                what: "the target",
                got: t.len(),
                expected: y.len(),
            }),
        }
    };
    let sse_of = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let prior = options.prior.as_ref();
    if let Some(p) = prior
        && p.reference.len() != k
    {
        return Err(LmError::Shape {
            what: "the prior's reference",
            got: p.reference.len(),
            expected: k,
        });
    }
    let cost_of = |r: &[f64], x: &[f64]| match prior {
        None => sse_of(r),
        Some(p) => {
            let d = DVector::from_iterator(k, x.iter().zip(&p.reference).map(|(x, r)| x - r));
            sse_of(r) + p.weight * d.norm_squared()
        }
    };
    let mut x = x0.to_vec();
    clamp(&mut x);
    let mut y = one(eval(&mut *problem, std::slice::from_ref(&x))).ok_or(LmError::Start)?;
    problem.accepted();
    let n = y.len();
    let mut r = residual_of(&*problem, &y)?;
    let mut cost = cost_of(&r, &x);
    let damping = &options.damping;
    let stop_rules = &options.stop;
    let mut lambda = damping.initial;
    let mut jac = DMatrix::zeros(n, k);
    let mut iterations = 0;
    // With secant updates: whether the last difference Jacobian was taken
    // at `x`, whether `jac` is still that Jacobian unchanged, and the
    // secant iterations since it.
    let mut fd_at_x = false;
    let mut jac_is_fd = false;
    let mut since_fresh = 0;
    // The last difference Jacobian, which the outcome returns.
    let mut fd_jac: Option<DMatrix<f64>> = None;
    let stop = loop {
        if sse_of(&r).sqrt() < stop_rules.residual {
            break LmStopReason::Residual;
        }
        if iterations == options.max_iterations && !options.final_jacobian {
            break LmStopReason::Iterations;
        }
        let last = iterations == options.max_iterations;
        let difference = match options.secant {
            None => true,
            Some(sec) => !fd_at_x && (iterations == 0 || since_fresh >= sec.refresh || last),
        };
        if difference {
            // Forward differences, downwards at the upper bound: the k
            // points first, evaluated in one call, then the columns.
            let mut points = Vec::with_capacity(k);
            let mut dens = Vec::with_capacity(k);
            for c in 0..k {
                let mut h = options.difference_step * scale[c];
                if x[c] + h > bounds[c].1 {
                    h = -h;
                }
                let mut xp = x.clone();
                xp[c] += h;
                dens.push(if options.exact_difference_step {
                    xp[c] - x[c]
                } else {
                    h
                });
                points.push(xp);
            }
            let outputs = eval(&mut *problem, &points);
            for (c, (yp, den)) in outputs.into_iter().zip(dens).enumerate() {
                let yp = yp.ok_or(LmError::Jacobian { parameter: c })?;
                if yp.len() != n {
                    return Err(LmError::Shape {
                        what: "the outputs",
                        got: yp.len(),
                        expected: n,
                    });
                }
                for i in 0..n {
                    jac[(i, c)] = (yp[i] - y[i]) / den;
                }
            }
            if options.secant.is_some() {
                fd_jac = Some(jac.clone());
            }
            if last {
                break LmStopReason::Iterations;
            }
            iterations += 1;
            fd_at_x = true;
            jac_is_fd = true;
            since_fresh = 0;
        } else {
            if last {
                break LmStopReason::Iterations;
            }
            iterations += 1;
            since_fresh = since_fresh.saturating_add(1);
        }
        let normal = |jac: &DMatrix<f64>, r: &[f64], x: &[f64]| {
            let jt = jac.transpose();
            let mut a = &jt * jac;
            let mut g = &jt * DVector::from_column_slice(r);
            if let Some(p) = prior {
                for i in 0..k {
                    a[(i, i)] += p.weight;
                    g[i] += (x[i] - p.reference[i]) * p.weight;
                }
            }
            (a, g)
        };
        let (mut a, mut g) = normal(&jac, &r, &x);
        let mut accepted = false;
        let mut ended = None;
        let mut trials = 0;
        let lambda_before = lambda;
        // Whether the last trial's step came from a difference Jacobian.
        let mut trial_fd = true;
        while trials < damping.max_trials && lambda < damping.max {
            trials += 1;
            trial_fd = jac_is_fd;
            let mut m = a.clone();
            for i in 0..k {
                let d = a[(i, i)].max(damping.min_diagonal / (scale[i] * scale[i]));
                m[(i, i)] += lambda * d;
            }
            let Some(step) = m.lu().solve(&(-&g)) else {
                lambda *= damping.singular;
                continue;
            };
            let mut xn: Vec<f64> = (0..k).map(|i| x[i] + step[i]).collect();
            clamp(&mut xn);
            let moved = (0..k)
                .map(|i| ((xn[i] - x[i]) / scale[i]).abs())
                .fold(0.0, f64::max);
            if moved < stop_rules.trial_step {
                ended = Some(LmStopReason::Step);
                break;
            }
            let evaluated = one(eval(&mut *problem, std::slice::from_ref(&xn)));
            if let Some(yn) = &evaluated
                && yn.len() != n
            {
                return Err(LmError::Shape {
                    what: "the outputs",
                    got: yn.len(),
                    expected: n,
                });
            }
            if options.secant.is_some()
                && let Some(yn) = &evaluated
            {
                secant_update(&mut jac, &x, &xn, &y, yn, scale);
                jac_is_fd = false;
            }
            let trial = match evaluated {
                Some(yn) => {
                    let rn = residual_of(&*problem, &yn)?;
                    let cn = cost_of(&rn, &xn);
                    (cn < cost).then_some((yn, rn, cn))
                }
                None => None,
            };
            let Some((yn, rn, cn)) = trial else {
                lambda *= damping.reject;
                if options.secant.is_some() {
                    (a, g) = normal(&jac, &r, &x);
                }
                continue;
            };
            problem.accepted();
            let gain = cost - cn;
            let relative = gain / cost.max(1e-300);
            x = xn;
            y = yn;
            r = rn;
            cost = cn;
            lambda = (lambda * damping.accept.0 / damping.accept.1).max(damping.floor);
            accepted = true;
            fd_at_x = false;
            if relative < stop_rules.relative_gain || gain < stop_rules.absolute_gain {
                ended = Some(LmStopReason::Gain);
            } else if moved < stop_rules.accepted_step {
                ended = Some(LmStopReason::Step);
            }
            break;
        }
        // A secant Jacobian that stops the solve is replaced by a
        // difference one at the current iterate before the solve may end.
        let stale = options.secant.is_some()
            && match (ended.is_some(), accepted) {
                (true, _) => !trial_fd,
                (false, false) => !fd_at_x,
                (false, true) => false,
            };
        if stale {
            fd_at_x = false;
            since_fresh = usize::MAX;
            if !accepted {
                lambda = lambda_before;
            }
            continue;
        }
        if let Some(reason) = ended {
            break reason;
        }
        if !accepted {
            break LmStopReason::NoDescent;
        }
    };
    Ok(LmOutcome {
        sse: sse_of(&r),
        x,
        outputs: y,
        residual: r,
        jacobian: fd_jac.unwrap_or(jac),
        evaluations,
        failures,
        stop,
    })
}

/// Broyden's rank-one update (see [`Secant`]) of `jac` at `x` (outputs `y`)
/// with the evaluated point `xn` (outputs `yn`), in the metric of `scale`.
fn secant_update(
    jac: &mut DMatrix<f64>,
    x: &[f64],
    xn: &[f64],
    y: &[f64],
    yn: &[f64],
    scale: &[f64],
) {
    let k = x.len();
    let dx: Vec<f64> = (0..k).map(|i| xn[i] - x[i]).collect();
    let w: Vec<f64> = (0..k).map(|i| dx[i] / (scale[i] * scale[i])).collect();
    let den: f64 = (0..k).map(|i| dx[i] * w[i]).sum();
    if !(den > 0.0 && den.is_finite()) {
        return;
    }
    for row in 0..y.len() {
        let predicted: f64 = (0..k).map(|c| jac[(row, c)] * dx[c]).sum();
        let miss = (yn[row] - y[row]) - predicted;
        if !miss.is_finite() {
            continue;
        }
        for c in 0..k {
            jac[(row, c)] += miss * w[c] / den;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A NaN anywhere in the residual is an infinite norm, never a
    /// converged 0 (reference: the definition; exact).
    #[test]
    fn nan_residual_is_not_converged() {
        assert_eq!(
            scaled_max_norm(&[0.0, f64::NAN], &[1.0, 1.0]),
            f64::INFINITY
        );
        assert_eq!(scaled_max_norm(&[0.5, -2.0], &[1.0, 4.0]), 0.5);
    }

    struct Quadratic;
    impl Equations for Quadratic {
        fn residual(&mut self, x: &[f64], r: &mut [f64]) {
            r[0] = x[0] * x[0] - 2.0;
            r[1] = x[1] - x[0];
        }
    }

    /// Newton's method on x² = 2, y = x from (1, 0) reaches (√2, √2)
    /// (reference: the closed form) to 1e-14.
    #[test]
    fn newton_solves_a_small_system() {
        let mut x = vec![1.0, 0.0];
        let options = NewtonOptions {
            scale: &[1.0, 1.0],
            tolerance: 1e-14,
            step_tolerance: 1e-16,
            max_iterations: 30,
            fallback_tolerance: 1e-9,
            min_step_fraction: 1e-3,
        };
        let out = newton(&mut Quadratic, &mut x, &options, |e, x, r, _, _| {
            dense_newton_direction(e, x, r, |_| 1e-6).ok_or(())
        })
        .unwrap();
        assert!(matches!(out, NewtonOutcome::Converged(_)), "{out:?}");
        for v in x {
            assert!((v - 2f64.sqrt()).abs() < 1e-14, "{v}");
        }
    }

    fn lm_options() -> LmOptions {
        LmOptions {
            max_iterations: 50,
            difference_step: 1e-4,
            exact_difference_step: false,
            final_jacobian: true,
            damping: Damping {
                initial: 1e-3,
                accept: (1.0, 3.0),
                floor: 1e-9,
                reject: 4.0,
                singular: 10.0,
                max: 1e8,
                max_trials: usize::MAX,
                min_diagonal: 1e-12,
            },
            prior: None,
            secant: None,
            stop: LmStop {
                residual: 0.0,
                trial_step: 1e-12,
                accepted_step: 0.0,
                relative_gain: 0.0,
                absolute_gain: 0.0,
            },
        }
    }

    /// A line y = a t + b through exact data: the fit returns (a, b) = (2,
    /// −1) (reference: the data's own parameters) to 1e-6, and a bound
    /// a ≤ 1.5 holds the answer on the bound.
    #[test]
    fn levenberg_marquardt_fits_a_line_within_bounds() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let mut line = |x: &[f64]| Some(t.iter().map(|t| x[0] * t + x[1]).collect::<Vec<_>>());
        struct Data<'a, F>(&'a mut F, Vec<f64>);
        impl<F: FnMut(&[f64]) -> Option<Vec<f64>>> LeastSquares for Data<'_, F> {
            fn outputs(&mut self, x: &[f64]) -> Option<Vec<f64>> {
                (self.0)(x)
            }
            fn target(&self) -> Option<&[f64]> {
                Some(self.1.as_slice())
            }
        }
        let data: Vec<f64> = t.iter().map(|t| 2.0 * t - 1.0).collect();
        let free = [(-10.0, 10.0), (-10.0, 10.0)];
        let out = levenberg_marquardt(
            &mut Data(&mut line, data.clone()),
            &[0.0, 0.0],
            &free,
            &[1.0, 1.0],
            &lm_options(),
        )
        .unwrap();
        assert!(
            (out.x[0] - 2.0).abs() < 1e-6 && (out.x[1] + 1.0).abs() < 1e-6,
            "{out:?}"
        );
        let bounded = [(-10.0, 1.5), (-10.0, 10.0)];
        let out = levenberg_marquardt(
            &mut Data(&mut line, data),
            &[0.0, 0.0],
            &bounded,
            &[1.0, 1.0],
            &lm_options(),
        )
        .unwrap();
        assert_eq!(out.x[0], 1.5, "{out:?}");
    }

    /// Outputs that cannot be evaluated at the start are an error, not a
    /// fit (reference: the definition).
    #[test]
    fn unevaluable_start_is_an_error() {
        let mut never = |_: &[f64]| -> Option<Vec<f64>> { None };
        let e = levenberg_marquardt(&mut never, &[0.0], &[(-1.0, 1.0)], &[1.0], &lm_options());
        assert_eq!(e.unwrap_err(), LmError::Start);
    }
    /// Secant updates reach the difference solve's minimum of a nonlinear
    /// fit, with fewer evaluations, and end on a difference Jacobian.
    /// Reference: the data's own parameters (two decaying exponentials,
    /// y = a₁ e^(−b₁ t) + a₂ e^(−b₂ t), exact data), to 1e-6 (the stopping
    /// rules' trial step is 1e-12 of the unit scales); the Jacobian against
    /// a forward difference at the returned point, to 1e-9 (the same
    /// formula at the same point, or at the iterate before it, 1e-6 away).
    #[test]
    fn secant_updates_reach_the_same_fit_with_fewer_evaluations() {
        let t: Vec<f64> = (0..40).map(|i| i as f64 * 0.1).collect();
        let truth = [2.0, 1.3, -1.0, 0.4];
        let model = |x: &[f64]| -> Vec<f64> {
            t.iter()
                .map(|t| x[0] * (-x[1] * t).exp() + x[2] * (-x[3] * t).exp())
                .collect()
        };
        let data = model(&truth);
        let mut residual = |x: &[f64]| {
            Some(
                model(x)
                    .iter()
                    .zip(&data)
                    .map(|(m, d)| m - d)
                    .collect::<Vec<_>>(),
            )
        };
        let bounds = [(-10.0, 10.0); 4];
        let scale = [1.0; 4];
        let x0 = [1.5, 1.0, -0.5, 0.2];
        let plain = lm_options();
        let secant = LmOptions {
            secant: Some(Secant { refresh: 4 }),
            ..lm_options()
        };
        let a = levenberg_marquardt(&mut residual, &x0, &bounds, &scale, &plain).unwrap();
        let b = levenberg_marquardt(&mut residual, &x0, &bounds, &scale, &secant).unwrap();
        for (out, what) in [(&a, "difference"), (&b, "secant")] {
            for (v, w) in out.x.iter().zip(&truth) {
                assert!((v - w).abs() < 1e-6, "{what}: {:?}", out.x);
            }
        }
        assert!(
            b.evaluations < a.evaluations,
            "secant {} vs difference {} evaluations",
            b.evaluations,
            a.evaluations
        );
        let r0 = residual(&b.x).unwrap();
        for c in 0..4 {
            let mut xp = b.x.clone();
            xp[c] += 1e-4;
            let rp = residual(&xp).unwrap();
            for i in 0..t.len() {
                let fd = (rp[i] - r0[i]) / 1e-4;
                assert!(
                    (b.jacobian[(i, c)] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "column {c}, row {i}: {} vs {fd}",
                    b.jacobian[(i, c)]
                );
            }
        }
    }

    /// A problem that evaluates a difference Jacobian's points in one call
    /// (here in reverse order, as a parallel map may finish them) gets the
    /// same solve, bit for bit, as one evaluated point by point (reference:
    /// the default `outputs_many`), with and without secant updates.
    #[test]
    fn points_evaluated_at_once_give_the_same_solve() {
        let t: Vec<f64> = (0..30).map(|i| i as f64 * 0.1).collect();
        let model = |x: &[f64]| -> Vec<f64> {
            t.iter()
                .map(|t| x[0] * (-x[1] * t).exp() + x[2] * t * t - x[3])
                .collect()
        };
        let data = model(&[1.7, 0.9, 0.3, -0.2]);
        let residual = |x: &[f64]| -> Option<Vec<f64>> {
            Some(model(x).iter().zip(&data).map(|(m, d)| m - d).collect())
        };
        struct Batched<F> {
            f: F,
            batches: usize,
        }
        impl<F: Fn(&[f64]) -> Option<Vec<f64>>> LeastSquares for Batched<F> {
            fn outputs(&mut self, x: &[f64]) -> Option<Vec<f64>> {
                (self.f)(x)
            }
            fn outputs_many(&mut self, xs: &[Vec<f64>]) -> Vec<Option<Vec<f64>>> {
                self.batches += 1;
                let mut out: Vec<Option<Vec<f64>>> = xs.iter().rev().map(|x| (self.f)(x)).collect();
                out.reverse();
                out
            }
        }
        let bounds = [(-10.0, 10.0); 4];
        let scale = [1.0; 4];
        let x0 = [1.0, 0.5, 0.0, 0.0];
        for secant in [None, Some(Secant { refresh: 4 })] {
            let options = LmOptions {
                secant,
                ..lm_options()
            };
            let mut one = residual;
            let a = levenberg_marquardt(&mut one, &x0, &bounds, &scale, &options).unwrap();
            let mut many = Batched {
                f: residual,
                batches: 0,
            };
            let b = levenberg_marquardt(&mut many, &x0, &bounds, &scale, &options).unwrap();
            assert!(many.batches > 0);
            assert_eq!(a, b, "secant {secant:?}");
        }
    }
}
