//! Stage 2, the screening: one simulation per parameter gives the
//! sensitivity of every residual to it; the linearised least-squares problem
//! is then solved for every set of up to three effects.

use super::super::analysis::{Window, whitened};
use super::super::measured::Measured;
use super::super::predict::Prediction;
use super::outcome::{NotTestable, Progress, fmt_num};
use super::search::{Ctx, par_map, sse};

/// An effect at its typical size must move the judged samples by at least
/// this much (sum of squared whitened changes, i.e. 3 noise standard
/// deviations in all) for the run to be able to test it.
pub const TESTABLE_CHI2: f64 = 9.0;

/// The screening step of each parameter, a fraction of its typical size.
pub const SCREEN_STEP: f64 = 0.25;

/// The screening: sensitivities of the whitened residual (train and held-out
/// samples separately) to each parameter, per unit of the parameter.
pub(super) struct Screen {
    /// Nominal residuals.
    pub(super) r_train: Vec<f64>,
    /// Columns: per parameter, d(residual)/d(parameter) on train and judge,
    /// in single precision: a column is a finite difference over a quarter
    /// of the parameter's typical size, whose truncation error (the
    /// response's curvature) is far above f32's 6e-8, and a search holds
    /// one per parameter and sample (half the bytes of f64). Products are
    /// formed in f64.
    pub(super) j_train: Vec<Option<Column>>,
    pub(super) j_judge: Vec<Option<Column>>,
    /// The products of the fitting columns with each other and with the
    /// residual, computed once for a large search space
    /// ([`Screen::with_gram`]); `None` computes them per set.
    pub(super) gram: Option<Gram>,
}

/// A screening column (see [`Screen::j_train`]).
pub(super) type Column = Vec<f32>;

/// c_i · c_j in f64.
fn dot(ci: &[f32], cj: &[f32]) -> f64 {
    ci.iter()
        .zip(cj)
        .map(|(&a, &b)| f64::from(a) * f64::from(b))
        .sum()
}

/// Products of the screening's fitting columns: `a[(i, j)]` = c_i · c_j,
/// `g[i]` = c_i · r (0 where a column is missing), in the order and with
/// the sums [`linear_fit`] would form.
pub(super) struct Gram {
    pub(super) a: nalgebra::DMatrix<f64>,
    pub(super) g: nalgebra::DVector<f64>,
}

impl Screen {
    /// The screen with its [`Gram`] products, for searches over many sets:
    /// the same numbers as forming them per set, at the cost of one product
    /// per pair of columns.
    pub(super) fn with_gram(mut self) -> Self {
        let p = self.j_train.len();
        let n = self.r_train.len();
        let rows: Vec<usize> = (0..p).collect();
        let cols = &self.j_train;
        let r = &self.r_train;
        let products = par_map(
            &rows,
            |&i| {
                let Some(ci) = cols[i].as_ref() else {
                    return (vec![0.0; p], 0.0);
                };
                let row = (0..p)
                    .map(|j| match cols[j].as_ref() {
                        Some(cj) if j >= i => dot(ci, cj),
                        _ => 0.0,
                    })
                    .collect();
                (row, (0..n).map(|s| f64::from(ci[s]) * r[s]).sum())
            },
            |_| {},
        );
        let mut a = nalgebra::DMatrix::<f64>::zeros(p, p);
        let mut g = nalgebra::DVector::<f64>::zeros(p);
        for (i, (row, gi)) in products.into_iter().enumerate() {
            for j in i..p {
                a[(i, j)] = row[j];
                a[(j, i)] = row[j];
            }
            g[i] = gi;
        }
        self.gram = Some(Gram { a, g });
        self
    }
}

/// The linearised fit of a set of parameters from the base values `x_base`:
/// SSE and the step, inside the parameters' bounds (a parameter whose free
/// optimum lies outside is held on the bound and the others re-solved, one at
/// a time: the data may want a negative payload, which no robot has).
pub(super) fn linear_fit(
    sc: &Screen,
    ctx: &Ctx,
    idx: &[usize],
    x_base: &[f64],
) -> Option<(f64, Vec<f64>)> {
    let k = idx.len();
    let n = sc.r_train.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut g = nalgebra::DVector::<f64>::zeros(k);
    for (p, &i) in idx.iter().enumerate() {
        let ci = sc.j_train[i].as_ref()?;
        for (q, &j) in idx.iter().enumerate().skip(p) {
            let cj = sc.j_train[j].as_ref()?;
            let v: f64 = match &sc.gram {
                Some(gr) => gr.a[(i, j)],
                None => dot(ci, cj),
            };
            a[(p, q)] = v;
            a[(q, p)] = v;
        }
        g[p] = match &sc.gram {
            Some(gr) => gr.g[i],
            None => (0..n).map(|s| f64::from(ci[s]) * sc.r_train[s]).sum(),
        };
        if let Some(sd) = ctx.params[i].spec.prior_sd {
            a[(p, p)] += 1.0 / (sd * sd);
        }
    }
    // A little ridge keeps collinear sets, and parameters the run does not
    // move at all (a cable never pulled), solvable: 1e-9 of the largest
    // diagonal entry on every one.
    let ridge = 1e-9 * (0..k).map(|p| a[(p, p)]).fold(0.0, f64::max) + 1e-300;
    for p in 0..k {
        a[(p, p)] += ridge;
    }
    // The residual is measured - predicted and the columns are
    // d(residual)/dθ, so residual(δ) = r + J δ and
    // SSE(δ) = |r|² + 2 gᵀδ + δᵀ A δ (+ the priors, inside A).
    let lim: Vec<(f64, f64)> = idx
        .iter()
        .map(|&i| {
            let b = ctx.params[i].spec.bounds;
            (b.0 - x_base[i], b.1 - x_base[i])
        })
        .collect();
    let mut fixed: Vec<Option<f64>> = vec![None; k];
    let mut d = nalgebra::DVector::<f64>::zeros(k);
    for _ in 0..=k {
        let free: Vec<usize> = (0..k).filter(|&p| fixed[p].is_none()).collect();
        for p in 0..k {
            d[p] = fixed[p].unwrap_or(0.0);
        }
        if !free.is_empty() {
            let mut af = nalgebra::DMatrix::<f64>::zeros(free.len(), free.len());
            let mut rhs = nalgebra::DVector::<f64>::zeros(free.len());
            for (u, &p) in free.iter().enumerate() {
                let mut v = -g[p];
                for q in 0..k {
                    if let Some(c) = fixed[q] {
                        v -= a[(p, q)] * c;
                    }
                }
                rhs[u] = v;
                for (w, &q) in free.iter().enumerate() {
                    af[(u, w)] = a[(p, q)];
                }
            }
            let sol = af.cholesky()?.solve(&rhs);
            for (u, &p) in free.iter().enumerate() {
                d[p] = sol[u];
            }
        }
        // The worst violation, in units of the parameter's typical size.
        let worst = free
            .iter()
            .map(|&p| {
                let s = ctx.params[idx[p]].spec.scale;
                let over = (d[p] - lim[p].1).max(lim[p].0 - d[p]) / s;
                (over, p)
            })
            .filter(|(o, _)| *o > 0.0)
            .max_by(|x, y| x.0.total_cmp(&y.0));
        match worst {
            Some((_, p)) => fixed[p] = Some(d[p].clamp(lim[p].0, lim[p].1)),
            None => break,
        }
    }
    let s = sse(&sc.r_train) + 2.0 * g.dot(&d) + (d.transpose() * &a * &d)[(0, 0)];
    Some((s.max(0.0), d.iter().copied().collect()))
}

pub(super) fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut c: Vec<usize> = (0..k).collect();
    if k == 0 || k > n {
        return out;
    }
    loop {
        out.push(c.clone());
        let mut i = k;
        loop {
            if i == 0 {
                return out;
            }
            i -= 1;
            if c[i] != i + n - k {
                break;
            }
            if i == 0 && c[0] == n - k {
                return out;
            }
        }
        c[i] += 1;
        for j in i + 1..k {
            c[j] = c[j - 1] + 1;
        }
    }
}

/// The screening runs: one simulation per candidate parameter, moved by
/// [`SCREEN_STEP`] of its typical size from the base, gives the columns of
/// the linearised problem on the fitting and the judging samples. Returns
/// them with the candidate parameters' indices.
pub(super) fn screen_params(
    ctx: &Ctx,
    m: &Measured,
    base_pred: &Prediction,
    x_base: &[f64],
    progress: Progress,
) -> (Screen, Vec<usize>) {
    // Screening: one simulation per candidate parameter.
    let cand_params: Vec<usize> = (0..ctx.params.len())
        .filter(|i| !ctx.frame.contains(i))
        .collect();
    let cols = screen_columns(ctx, m, base_pred, x_base, &cand_params, progress, 1);
    let mut screen = Screen {
        r_train: whitened(m, base_pred, &ctx.noise, ctx.val.train()),
        j_train: vec![None; ctx.params.len()],
        j_judge: vec![None; ctx.params.len()],
        gram: None,
    };
    for (&i, c) in cand_params.iter().zip(cols) {
        if let Some((a, b)) = c {
            screen.j_train[i] = Some(a);
            screen.j_judge[i] = Some(b);
        }
    }
    (screen, cand_params)
}

/// The screening columns of parameters `list`: for each, the whitened
/// residual's change on the fitting and the judging samples per unit of the
/// parameter, moved by [`SCREEN_STEP`] of its typical size from `x_base`
/// (`None` where the model could not be simulated). Reports progress as
/// stage `stage`.
#[allow(clippy::too_many_arguments)]
pub(super) fn screen_columns(
    ctx: &Ctx,
    m: &Measured,
    base_pred: &Prediction,
    x_base: &[f64],
    list: &[usize],
    progress: Progress,
    stage: usize,
) -> Vec<Option<(Column, Column)>> {
    progress(0, list.len(), stage);
    let base_train = whitened(m, base_pred, &ctx.noise, ctx.val.train());
    let base_judge = whitened(m, base_pred, &ctx.noise, ctx.val.judge());
    par_map(
        list,
        |&i| {
            // A quarter of the typical size: small enough that effects
            // whose response saturates (hardening, friction) are screened by
            // their slope near the nominal model, large enough to stay clear
            // of the integrator's round-off.
            let s = &ctx.params[i].spec;
            let mut h = SCREEN_STEP * s.scale;
            if x_base[i] + h > s.bounds.1 {
                h = -h;
            }
            let mut x = x_base.to_vec();
            x[i] += h;
            let fx = ctx.build(&[i], &[x[i]]);
            let p = ctx.predict(&fx)?;
            let col = |w: Window, b: &[f64]| {
                let a = whitened(m, &p, &ctx.noise, w);
                a.iter()
                    .zip(b)
                    .map(|(a, b)| ((a - b) / h) as f32)
                    .collect::<Column>()
            };
            Some((
                col(ctx.val.train(), &base_train),
                col(ctx.val.judge(), &base_judge),
            ))
        },
        |d| progress(d, list.len(), stage),
    )
}

/// Which effects the run can judge: each needs its typical size to move the
/// fitting and the judging samples by at least [`TESTABLE_CHI2`]. Returns
/// the testable effects' indices and why each other one is not.
pub(super) fn testability(
    ctx: &Ctx,
    screen: &Screen,
    cand_params: &[usize],
    frame_effect: Option<usize>,
) -> (Vec<usize>, Vec<NotTestable>) {
    // Testability of each effect.
    let mut not_testable = Vec::new();
    let mut testable = Vec::new();
    for (e, spec) in ctx.effects.iter().enumerate() {
        if Some(e) == frame_effect {
            continue;
        }
        let own: Vec<usize> = cand_params
            .iter()
            .copied()
            .filter(|&i| ctx.params[i].effect == e)
            .collect();
        if own.is_empty() {
            // Not screened here (a library effect beside the dictionary's).
            continue;
        }
        let chi = |cols: &Vec<Option<Column>>| {
            own.iter()
                .map(|&i| {
                    let s = ctx.params[i].spec.scale;
                    cols[i]
                        .as_ref()
                        .map(|c| c.iter().map(|&v| (f64::from(v) * s).powi(2)).sum::<f64>())
                        .unwrap_or(0.0)
                })
                .fold(0.0, f64::max)
        };
        let (ct, cj) = (chi(&screen.j_train), chi(&screen.j_judge));
        let failed = own.iter().any(|&i| screen.j_train[i].is_none());
        if failed {
            not_testable.push(NotTestable {
                effect: spec.name.clone(),
                reason: "the model could not be simulated with it at its typical size".into(),
            });
        } else if ct < TESTABLE_CHI2 || cj < TESTABLE_CHI2 {
            let which = if ct < TESTABLE_CHI2 && cj < TESTABLE_CHI2 {
                "the measured data"
            } else if ct < TESTABLE_CHI2 {
                "the fitting samples"
            } else {
                "the judging samples"
            };
            let p0 = &ctx.params[own[0]].spec;
            not_testable.push(NotTestable {
                effect: spec.name.clone(),
                reason: format!(
                    "at a typical size ({} {}) it changes {which} by only {:.1} noise standard deviations in all (needs 3); identified by: {}",
                    fmt_num(p0.scale),
                    if p0.unit.is_empty() { "factor" } else { p0.unit },
                    ct.min(cj).sqrt(),
                    p0.identified_by
                ),
            });
        } else {
            testable.push(e);
        }
    }
    (testable, not_testable)
}
