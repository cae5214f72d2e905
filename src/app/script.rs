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

use crate::files::FileError;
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

/// What an action does, named by its key: `drag = {..}`, `release = true`,
/// `forces = [..]`, `lock = true|false`, `screenshot = "file.png"`,
/// `quit = true`.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum Act {
    /// Drags a guider toward a world point.
    Drag(ScriptDrag),
    /// Releases the drag (`true`; `false` does nothing).
    Release(bool),
    /// Sets the motor forces, N, in cable order.
    Forces(Vec<f64>),
    /// Locks (`true`) or unlocks the backbone.
    Lock(bool),
    /// Saves a screenshot to this path.
    Screenshot(String),
    /// Ends the run (`true`; `false` does nothing).
    Quit(bool),
}

/// The keys of an action that name what it does, in [`Act`]'s order.
const ACT_KEYS: &str = "drag, release, forces, lock, screenshot, quit";

/// One action: a time and exactly one [`Act`] (the type admits no other:
/// an `[[action]]` with none or two is refused where it is written).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Action {
    /// When, s of sim time.
    pub t: f64,
    /// What it does.
    #[serde(flatten)]
    pub act: Act,
}

/// A key of an `[[action]]` table.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ActionKey {
    T,
    Drag,
    Release,
    Forces,
    Lock,
    Screenshot,
    Quit,
}

/// Reads a key, refusing a second kind of action (the error is placed at
/// that key).
struct KeySeed(Option<ActionKey>);

impl<'de> serde::de::DeserializeSeed<'de> for KeySeed {
    type Value = ActionKey;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<ActionKey, D::Error> {
        let name = String::deserialize(d)?;
        let key = ActionKey::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| serde::de::Error::unknown_field(&name, ActionKey::NAMES))?;
        match self.0 {
            Some(first) if key != ActionKey::T => Err(serde::de::Error::custom(format!(
                "`{}` in an action that sets `{}`: expected exactly one of {ACT_KEYS} per [[action]]",
                key.name(),
                first.name()
            ))),
            _ => Ok(key),
        }
    }
}

impl ActionKey {
    const ALL: [ActionKey; 7] = [
        ActionKey::T,
        ActionKey::Drag,
        ActionKey::Release,
        ActionKey::Forces,
        ActionKey::Lock,
        ActionKey::Screenshot,
        ActionKey::Quit,
    ];
    /// The keys as written, in the order of [`ActionKey::ALL`].
    const NAMES: &'static [&'static str] = &[
        "t",
        "drag",
        "release",
        "forces",
        "lock",
        "screenshot",
        "quit",
    ];

    fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl<'de> Deserialize<'de> for Action {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Action, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Action;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "an action: `t` and one of {ACT_KEYS}")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<Action, A::Error> {
                let mut t: Option<f64> = None;
                let mut act: Option<(ActionKey, Act)> = None;
                while let Some(key) = map.next_key_seed(KeySeed(act.as_ref().map(|a| a.0)))? {
                    let value = match key {
                        ActionKey::T => {
                            t = Some(map.next_value()?);
                            continue;
                        }
                        ActionKey::Drag => Act::Drag(map.next_value()?),
                        ActionKey::Release => Act::Release(map.next_value()?),
                        ActionKey::Forces => Act::Forces(map.next_value()?),
                        ActionKey::Lock => Act::Lock(map.next_value()?),
                        ActionKey::Screenshot => Act::Screenshot(map.next_value()?),
                        ActionKey::Quit => Act::Quit(map.next_value()?),
                    };
                    act = Some((key, value));
                }
                let t: f64 = t.ok_or_else(|| serde::de::Error::missing_field("t"))?;
                match act {
                    Some((_, act)) => Ok(Action { t, act }),
                    None => Err(serde::de::Error::custom(format!(
                        "action at t = {}: expected exactly one of {ACT_KEYS}",
                        crate::text::num(t)
                    ))),
                }
            }
        }
        d.deserialize_map(V)
    }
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
    pub fn from_toml(text: &str, file: &str) -> Result<Script, FileError> {
        use crate::files::{key_line, line_col};
        let text = &*crate::text::source_text(text);
        let mut s: Script = toml::from_str(text).map_err(|e| {
            // Without a span the place reads `0:0`.
            let (line, col) = e.span().map_or((0, 0), |sp| line_col(text, sp.start));
            FileError {
                file: file.to_owned(),
                line: Some(line),
                column: Some(col),
                message: crate::text::plain_words(e.message().trim_end()),
            }
        })?;
        crate::sim::scenario::shape_error(text, file, &s, &[])?;
        let at = |i: usize, key: &str, message: String| FileError {
            file: file.to_owned(),
            line: key_line(text, "action", i, key),
            column: None,
            message,
        };
        for (i, a) in s.action.iter().enumerate() {
            if let Act::Forces(f) = &a.act
                && let Some(bad) = f.iter().find(|x| !(x.is_finite() && **x >= 0.0))
            {
                return Err(at(
                    i,
                    "forces",
                    format!(
                        "action {} (t = {}): force {} N: expected forces ≥ 0 N (cables only pull)",
                        i + 1,
                        crate::text::num(a.t),
                        crate::text::num(*bad)
                    ),
                ));
            }
            if let Act::Drag(d) = &a.act {
                if let Some(bad) = d.anchor.iter().find(|x| !x.is_finite()) {
                    return Err(at(
                        i,
                        "drag",
                        format!(
                            "action {} (t = {}): drag anchor {}: expected a finite point in m",
                            i + 1,
                            crate::text::num(a.t),
                            crate::text::num(*bad)
                        ),
                    ));
                }
                if d.guider == 0 {
                    return Err(at(
                        i,
                        "drag",
                        format!(
                            "action {} (t = {}): drag guider 0: expected a guider from 1 (bottom)",
                            i + 1,
                            crate::text::num(a.t)
                        ),
                    ));
                }
            }
        }
        let spans = crate::files::TomlSpans::parse(text);
        s.lines = (0..s.action.len())
            .map(|i| spans.as_ref()?.key_line("action", i, "t"))
            .collect();
        s.forces_at = (0..s.action.len())
            .map(
                |i| match spans.as_ref().and_then(|p| p.key("action", i, "forces")) {
                    Some(at) => {
                        let (l, c) = line_col(text, at.value.start);
                        (Some(l), Some(c))
                    }
                    None => (None, None),
                },
            )
            .collect();
        s.file = file.to_owned();
        for (i, a) in s.action.iter().enumerate() {
            if !a.t.is_finite() || a.t < 0.0 {
                return Err(FileError::whole(
                    file,
                    format!("action {}: t must be ≥ 0 s", i + 1),
                ));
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
    pub fn check_guiders(&self, n: usize) -> Result<(), FileError> {
        for (a, line) in self.action.iter().zip(&self.lines) {
            if let Act::Drag(d) = &a.act
                && d.guider > n
            {
                return Err(FileError {
                    file: self.file.clone(),
                    line: *line,
                    column: None,
                    message: format!(
                        "action at t = {}: drag guider {}: expected a guider from 1 (bottom) to {n} (top)",
                        crate::text::num(a.t),
                        d.guider
                    ),
                });
            }
        }
        Ok(())
    }

    /// Checks that every `forces` action has one force per cable of a
    /// robot with `cables` cables; the error names file:line:column.
    pub fn check_cables(&self, cables: usize) -> Result<(), FileError> {
        for (a, at) in self.action.iter().zip(&self.forces_at) {
            if let Act::Forces(f) = &a.act
                && f.len() != cables
            {
                return Err(FileError {
                    file: self.file.clone(),
                    line: at.0,
                    column: at.1,
                    message: format!(
                        "`forces` has {} elements: expected {cables} (one per cable)",
                        f.len()
                    ),
                });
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
            .filter_map(|a| match &a.act {
                Act::Screenshot(p) => Some(std::path::PathBuf::from(p)),
                _ => None,
            })
            .collect()
    }

    /// Loads a script file.
    pub fn load(path: &std::path::Path) -> Result<Script, FileError> {
        let file = path.display().to_string();
        let text =
            crate::files::read_input(path).map_err(|e| FileError::whole(&file, e.to_string()))?;
        Self::from_toml(&text, &file)
    }

    /// Runs the actions due at sim time `t`.
    pub fn tick(&mut self, t: f64, ui: &mut AppUi) -> Tick {
        let mut tick = Tick::default();
        while let Some(a) = self.action.get(self.next) {
            if a.t > t {
                break;
            }
            match &a.act {
                Act::Drag(d) => ui.script_drag(
                    d.guider,
                    Some(glam::Vec3::new(
                        d.anchor[0] as f32,
                        d.anchor[1] as f32,
                        d.anchor[2] as f32,
                    )),
                ),
                Act::Release(true) => ui.script_drag(0, None),
                Act::Forces(f) => ui.apply(Intent::SetForces {
                    forces: f.clone(),
                    stop_teleop: false,
                }),
                Act::Lock(l) => ui.apply(Intent::SetLock(*l)),
                Act::Screenshot(p) => ui.screenshot_request = Some(p.into()),
                Act::Quit(true) => tick.quit = true,
                Act::Release(false) | Act::Quit(false) => {}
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
        assert_eq!((e.file.as_str(), e.line), ("s.toml", Some(3)), "{e}");
        let e = Script::from_toml("[[action]]\nt = 1\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("s.toml:1:1: action at t = 1: expected exactly one of drag,"),
            "{e}"
        );
        // Two kinds in one action: the error is at the second key.
        let e = Script::from_toml(
            "[[action]]\nt = 1\nquit = true\n[[action]]\nt = 2\ndrag = { guider = 1, anchor = [0, 0, 0] }\nforces = [1, 2, 3]\n",
            "s.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with(
                "s.toml:7:1: `forces` in an action that sets `drag`: expected exactly one of"
            ),
            "{e}"
        );
        let e = Script::from_toml("[[action]]\nt = 1\ndrg = 3\n", "s.toml").unwrap_err();
        assert!(
            e.message
                .contains("unknown field `drg`, expected one of `t`, `drag`"),
            "{e}"
        );
        let s = Script::from_toml(
            "[[action]]\nt = 2\nquit = true\n[[action]]\nt = 1\nrelease = true\n",
            "s.toml",
        )
        .unwrap();
        assert_eq!(s.action[0].t, 1.0, "sorted by time");
    }

    /// A drag of a guider above the robot's top and a `forces` action of
    /// the wrong length are refused at their lines.
    #[test]
    fn actions_are_checked_against_the_robot() {
        let s = Script::from_toml(
            "[[action]]\nt = 1\ndrag = { guider = 6, anchor = [0, 0, 0] }\n\
             [[action]]\nt = 2\nforces = [1, 2]\n",
            "s.toml",
        )
        .unwrap();
        let e = s.check_guiders(5).unwrap_err();
        assert_eq!((e.line, e.column), (Some(2), None), "{e}");
        assert_eq!(
            e.to_string(),
            "s.toml:2: action at t = 1: drag guider 6: expected a guider from 1 (bottom) to 5 (top)"
        );
        let e = s.check_cables(3).unwrap_err();
        assert_eq!((e.line, e.column), (Some(6), Some(10)), "{e}");
        assert_eq!(
            e.to_string(),
            "s.toml:6:10: `forces` has 2 elements: expected 3 (one per cable)"
        );
        let e = Script::from_toml("[[action]]\nt = -1\nquit = true\n", "s.toml").unwrap_err();
        assert_eq!(
            e,
            FileError::whole("s.toml", "action 1: t must be ≥ 0 s".into())
        );
    }
}
