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

use serde::Deserialize;

use super::driver::Command;
use super::ui::AppUi;

/// A drag of one guider toward a world point.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScriptDrag {
    /// Guider, 1-based.
    pub guider: usize,
    /// Anchor, m, world.
    pub anchor: [f64; 3],
}

/// One action; exactly one of the optional fields is set.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Action {
    /// When, s of sim time.
    pub t: f64,
    #[serde(default)]
    pub drag: Option<ScriptDrag>,
    #[serde(default)]
    pub release: Option<bool>,
    #[serde(default)]
    pub forces: Option<[f64; 3]>,
    #[serde(default)]
    pub lock: Option<bool>,
    #[serde(default)]
    pub screenshot: Option<String>,
    #[serde(default)]
    pub quit: Option<bool>,
}

/// A script file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Script {
    #[serde(default)]
    pub action: Vec<Action>,
    #[serde(skip)]
    next: usize,
}

/// What the window layer must do after a script tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tick {
    pub quit: bool,
}

impl Script {
    /// Parses a script; errors carry file:line:column.
    pub fn from_toml(text: &str, file: &str) -> Result<Script, String> {
        let mut s: Script = toml::from_str(text).map_err(|e| {
            let (line, col) = e
                .span()
                .map_or((0, 0), |sp| crate::sim::scenario::line_col(text, sp.start));
            format!("{file}:{line}:{col}: {}", e.message().trim_end())
        })?;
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
        s.action.sort_by(|a, b| a.t.total_cmp(&b.t));
        s.next = 0;
        Ok(s)
    }

    /// Loads a script file.
    pub fn load(path: &std::path::Path) -> Result<Script, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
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
            if let Some(f) = a.forces {
                ui.forces = f;
                ui.sim.command(Command::Forces { forces: f });
            }
            if let Some(l) = a.lock {
                ui.sim.command(Command::Lock { locked: l });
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
