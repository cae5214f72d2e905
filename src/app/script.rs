//! Scripted UI actions for unattended runs (the smoke test, screenshots,
//! demos): a TOML file of actions at sim times, executed through the same UI
//! code paths as the mouse and the controls.
//!
//! ```toml
//! [[action]]
//! t = 0.5                      # s of sim time
//! drag = { guider = 5, anchor = [0.08, 0.0, 0.25] }   # m, world
//! [[action]]
//! t = 2.0
//! release = true
//! [[action]]
//! t = 2.5
//! forces = [6.0, 0.0, 0.0]     # N
//! [[action]]
//! t = 3.0
//! screenshot = "app.png"
//! [[action]]
//! t = 3.5
//! quit = true
//! ```

use serde::{Deserialize, Serialize};

use super::panels::Intent;
use super::ui::AppUi;

/// A drag of one guider toward a world point.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptDrag {
    /// Guider, 1-based.
    pub guider: usize,
    /// Anchor, m, world.
    pub anchor: [f64; 3],
}

/// One action; exactly one of the optional fields is set.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Action {
    /// When, s of sim time.
    pub t: f64,
    #[serde(default)]
    pub drag: Option<ScriptDrag>,
    #[serde(default)]
    pub release: Option<bool>,
    #[serde(default)]
    pub forces: Option<Vec<f64>>,
    #[serde(default)]
    pub lock: Option<bool>,
    #[serde(default)]
    pub screenshot: Option<String>,
    #[serde(default)]
    pub quit: Option<bool>,
}

/// A script file.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Script {
    #[serde(default)]
    pub action: Vec<Action>,
    #[serde(skip)]
    next: usize,
    /// The hold time last sent to the sim thread.
    #[serde(skip)]
    sent_hold: Option<Option<f64>>,
    /// Line of each action's `[[action]]` header in the file (for errors
    /// found after loading), in file order.
    #[serde(skip)]
    lines: Vec<Option<usize>>,
    /// Line and column of each action's `forces` array, in action order.
    #[serde(skip)]
    forces_at: Vec<(Option<usize>, Option<usize>)>,
    #[serde(skip)]
    file: String,
}

/// What the window layer must do after a script tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tick {
    pub quit: bool,
}

impl Script {
    /// Parses a script; errors carry file:line:column. Times must be finite
    /// and ≥ 0, forces finite and ≥ 0 N, drag anchors finite, drag guiders
    /// ≥ 1 (see [`Script::check_guiders`] for the robot's top), arrays of
    /// exactly three numbers.
    pub fn from_toml(text: &str, file: &str) -> Result<Script, String> {
        use crate::sim::scenario::{find_key_line, location};
        let text = &*crate::text::source_text(text);
        let mut s: Script = toml::from_str(text).map_err(|e| {
            let (line, col) = e
                .span()
                .map_or((0, 0), |sp| crate::sim::scenario::line_col(text, sp.start));
            format!(
                "{file}:{line}:{col}: {}",
                crate::text::plain_words(e.message().trim_end())
            )
        })?;
        crate::sim::scenario::shape_error(text, file, &s, &[]).map_err(|e| e.to_string())?;
        let at = |i: usize, key: &str| location(find_key_line(text, "action", i, key), None);
        for (i, a) in s.action.iter().enumerate() {
            if let Some(f) = &a.forces
                && let Some(bad) = f.iter().find(|x| !(x.is_finite() && **x >= 0.0))
            {
                return Err(format!(
                    "{file}{}: action {} (t = {}): force {} N: expected forces ≥ 0 N (cables only pull)",
                    at(i, "forces"),
                    i + 1,
                    crate::text::num(a.t),
                    crate::text::num(*bad)
                ));
            }
            if let Some(d) = &a.drag {
                if let Some(bad) = d.anchor.iter().find(|x| !x.is_finite()) {
                    return Err(format!(
                        "{file}{}: action {} (t = {}): drag anchor {}: expected a finite point in m",
                        at(i, "drag"),
                        i + 1,
                        crate::text::num(a.t),
                        crate::text::num(*bad)
                    ));
                }
                if d.guider == 0 {
                    return Err(format!(
                        "{file}{}: action {} (t = {}): drag guider 0: expected a guider from 1 (bottom)",
                        at(i, "drag"),
                        i + 1,
                        crate::text::num(a.t)
                    ));
                }
            }
        }
        s.lines = (0..s.action.len())
            .map(|i| find_key_line(text, "action", i, "t"))
            .collect();
        s.forces_at = (0..s.action.len())
            .map(|i| {
                let line = find_key_line(text, "action", i, "forces");
                let col = line.and_then(|l| {
                    let t = text.lines().nth(l - 1)?;
                    let eq = t.find('=')?;
                    Some(t[eq..].find('[').map_or(eq, |b| eq + b) + 1)
                });
                (line, col)
            })
            .collect();
        s.file = file.to_owned();
        for (i, a) in s.action.iter().enumerate() {
            let set = [
                a.drag.is_some(),
                a.release.is_some(),
                a.forces.is_some(),
                a.lock.is_some(),
                a.screenshot.is_some(),
                a.quit.is_some(),
            ]
            .iter()
            .filter(|b| **b)
            .count();
            if set != 1 {
                return Err(format!(
                    "{file}: action {} (t = {}) must set exactly one of drag, release, forces, lock, screenshot, quit",
                    i + 1,
                    a.t
                ));
            }
            if !a.t.is_finite() || a.t < 0.0 {
                return Err(format!("{file}: action {}: t must be ≥ 0 s", i + 1));
            }
        }
        // Sort by time; the lines follow their actions.
        let mut order: Vec<usize> = (0..s.action.len()).collect();
        order.sort_by(|&x, &y| s.action[x].t.total_cmp(&s.action[y].t));
        s.action = order.iter().map(|&k| s.action[k].clone()).collect();
        s.lines = order.iter().map(|&k| s.lines[k]).collect();
        s.forces_at = order.iter().map(|&k| s.forces_at[k]).collect();
        s.next = 0;
        Ok(s)
    }

    /// Refuses drags of guiders the robot (of `n` guiders) does not have.
    pub fn check_guiders(&self, n: usize) -> Result<(), String> {
        for (a, line) in self.action.iter().zip(&self.lines) {
            if let Some(d) = &a.drag
                && d.guider > n
            {
                return Err(format!(
                    "{}{}: action at t = {}: drag guider {}: expected a guider from 1 (bottom) to {n} (top)",
                    self.file,
                    crate::sim::scenario::location(*line, None),
                    crate::text::num(a.t),
                    d.guider
                ));
            }
        }
        Ok(())
    }

    /// Checks that every `forces` action has one force per cable of a
    /// robot with `cables` cables; the error names file:line:column.
    pub fn check_cables(&self, cables: usize) -> Result<(), String> {
        for (a, at) in self.action.iter().zip(&self.forces_at) {
            if let Some(f) = &a.forces
                && f.len() != cables
            {
                return Err(format!(
                    "{}{}: `forces` has {} elements: expected {cables} (one per cable)",
                    self.file,
                    crate::sim::scenario::location(at.0, at.1),
                    f.len()
                ));
            }
        }
        Ok(())
    }

    /// Sim time of the next action not yet run, s.
    pub fn next_time(&self) -> Option<f64> {
        self.action.get(self.next).map(|a| a.t)
    }

    /// Tells the sim thread to wait at the next action's time (or at
    /// `exit_after`, or at `frame_end`, whichever is first), so that each
    /// action happens at its sim time however fast the sim runs.
    pub fn sync_hold(&mut self, ui: &AppUi, exit_after: Option<f64>, frame_end: Option<f64>) {
        let hold = [self.next_time(), exit_after, frame_end]
            .into_iter()
            .flatten()
            .reduce(f64::min);
        if self.sent_hold != Some(hold) {
            ui.sim.send(super::sim_thread::SimMessage::HoldAt(hold));
            self.sent_hold = Some(hold);
        }
    }

    /// The paths of the script's screenshots, in action order.
    pub fn screenshots(&self) -> Vec<std::path::PathBuf> {
        self.action
            .iter()
            .filter_map(|a| a.screenshot.as_ref().map(std::path::PathBuf::from))
            .collect()
    }

    /// Loads a script file.
    pub fn load(path: &std::path::Path) -> Result<Script, String> {
        let text =
            crate::files::read_input(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Runs the actions due at sim time `t`.
    pub fn tick(&mut self, t: f64, ui: &mut AppUi) -> Tick {
        let mut tick = Tick::default();
        while let Some(a) = self.action.get(self.next) {
            if a.t > t {
                break;
            }
            if let Some(d) = &a.drag {
                ui.script_drag(
                    d.guider,
                    Some(glam::Vec3::new(
                        d.anchor[0] as f32,
                        d.anchor[1] as f32,
                        d.anchor[2] as f32,
                    )),
                );
            }
            if a.release == Some(true) {
                ui.script_drag(0, None);
            }
            if let Some(f) = &a.forces {
                ui.apply(Intent::SetForces {
                    forces: f.clone(),
                    stop_teleop: false,
                });
            }
            if let Some(l) = a.lock {
                ui.apply(Intent::SetLock(l));
            }
            if let Some(p) = &a.screenshot {
                ui.screenshot_request = Some(p.into());
            }
            if a.quit == Some(true) {
                tick.quit = true;
            }
            self.next += 1;
        }
        tick
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_scripts_say_where() {
        let e = Script::from_toml("[[action]]\nt = 1\ndrg = 3\n", "s.toml").unwrap_err();
        assert!(e.starts_with("s.toml:3:"), "{e}");
        let e = Script::from_toml("[[action]]\nt = 1\n", "s.toml").unwrap_err();
        assert!(e.contains("exactly one"), "{e}");
        let s = Script::from_toml(
            "[[action]]\nt = 2\nquit = true\n[[action]]\nt = 1\nrelease = true\n",
            "s.toml",
        )
        .unwrap();
        assert_eq!(s.action[0].t, 1.0, "sorted by time");
    }
}
