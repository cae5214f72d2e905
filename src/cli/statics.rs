//! `srcbot statics`: the static equilibrium of a robot or scenario file.

use anyhow::{Context, Result, bail};
use srcbot::sim;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct StaticsArgs {
    /// Robot or scenario file (TOML), or a built-in scenario name.
    file: String,
    /// Cable tensions T1,T2,.. in N, in the file's cable order (default:
    /// the file's inputs at t = 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    tensions: Option<Vec<f64>>,
    /// Force on the top guider FX,FY,FZ, N, world frame (replaces the
    /// file's external loads when given with --tensions or alone).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    tip_force: Option<Vec<f64>>,
    /// Moment on the top guider MX,MY,MZ, N·m, world frame.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    tip_moment: Option<Vec<f64>>,
    /// Write every guider's pose (CSV: guider, x, y, z in m, then the
    /// rotation matrix row by row).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// A 3-vector option, or an error naming the flag.
fn vec3_arg(name: &str, v: Option<Vec<f64>>) -> Result<Option<[f64; 3]>> {
    match v {
        None => Ok(None),
        Some(v) => {
            let a: [f64; 3] = v.as_slice().try_into().map_err(|_| {
                anyhow::anyhow!("--{name}: {} values: expected three, X,Y,Z", v.len())
            })?;
            if a.iter().any(|x| !x.is_finite()) {
                bail!("--{name}: expected finite numbers");
            }
            Ok(Some(a))
        }
    }
}

/// Solves the static equilibrium and prints the tip's pose; writes every
/// guider's pose with `--out`.
pub fn statics(a: StaticsArgs) -> Result<()> {
    let StaticsArgs {
        file,
        tensions,
        tip_force,
        tip_moment,
        out,
    } = a;
    let sc = sim::Scenario::resolve(&file)?;
    let model = sc.model().with_context(|| file.clone())?;
    let force = vec3_arg("tip-force", tip_force)?;
    let moment = vec3_arg("tip-moment", tip_moment)?;
    let mut inputs = sc.inputs_at(0.0);
    let nc = model.cable_count();
    if let Some(t) = tensions {
        if t.len() > nc {
            bail!(
                "--tensions: {} values but {file} has {nc} cables: expected at most {nc}, in the file's cable order",
                t.len()
            );
        }
        if let Some(x) = t.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            bail!(
                "--tensions: {}: expected tensions ≥ 0 N (cables only pull)",
                srcbot::text::num(*x)
            );
        }
        inputs.motor_forces = t;
    }
    let n = model.guiders();
    if force.is_some() || moment.is_some() {
        inputs.external.clear();
        inputs.moments.clear();
    }
    if let Some(f) = force {
        inputs.external.push(sim::ExternalForce {
            guider: n,
            force: f,
        });
    }
    if let Some(m) = moment {
        inputs.moments.push(sim::ExternalMoment {
            guider: n,
            moment: m,
        });
    }
    let state = model.equilibrium(&inputs).with_context(|| file.clone())?;
    let mut ws = model.workspace();
    let obs = model.observe(&state, &inputs, &mut ws)?;
    let tip = obs.tip_in_world() * 1e3;
    srcbot::outln!("tip: {:.3} {:.3} {:.3} mm", tip.x, tip.y, tip.z)?;
    if let Some(top) = obs.world_from_guider.last() {
        let r = top.rotation;
        let z = r.column(2);
        srcbot::outln!("tip axis: {:.6} {:.6} {:.6}", z.x, z.y, z.z)?;
        let rv = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis();
        srcbot::outln!(
            "tip rotation vector: {:.6} {:.6} {:.6} rad ({:.3}°)",
            rv.x,
            rv.y,
            rv.z,
            rv.norm().to_degrees()
        )?;
    }
    if let Some(p) = out {
        let inputs_paths: Vec<&std::path::Path> = if sim::scenario::builtin(&file).is_none() {
            vec![std::path::Path::new(&file)]
        } else {
            Vec::new()
        };
        let mut f = srcbot::files::AtomicFile::create(&p, &inputs_paths)?;
        sim::run::write_pose_csv(&mut f, &obs)
            .with_context(|| format!("writing {}", p.display()))?;
        f.commit()
            .with_context(|| format!("writing {}", p.display()))?;
        srcbot::outln!("wrote {}", p.display())?;
    }
    Ok(())
}
