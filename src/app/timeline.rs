//! Cached states for seeking: copies of the sim thread's [`Driver`] (and its
//! measured-run [`Comparator`]) taken every so often while the run steps, so a
//! jump re-simulates from the nearest copy instead of from the start. A
//! copy steps on bit for bit as the original did, so a jump lands on the same
//! state either way. Copies are valid only while the run's plan is unchanged:
//! any new command, scenario or replay clears them.

use super::comparator::Comparator;
use super::driver::Driver;

/// The cached states of one plan.
#[derive(Clone, Default)]
pub struct Checkpoints {
    /// Take a copy every this many steps (0: never).
    pub every: u64,
    /// A jump restarts at least this many steps before its target, so the
    /// plots have that much history behind the target.
    pub context: u64,
    /// Most copies kept; beyond it every other one is dropped.
    pub max: usize,
    list: Vec<(Driver, Option<Comparator>)>,
}

impl Checkpoints {
    /// Copies every `every` steps, jumps `context` steps of history.
    pub fn new(every: u64, context: u64) -> Self {
        Checkpoints {
            every,
            context,
            max: 512,
            list: Vec::new(),
        }
    }

    /// Forgets every copy (the plan changed).
    pub fn clear(&mut self) {
        self.list.clear();
    }

    /// Copies held.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Offers the state after a step: kept when it lies on the grid and is
    /// later than the last copy.
    pub fn offer(&mut self, driver: &Driver, comparator: Option<&Comparator>) {
        let step = driver.state().step;
        if self.every == 0 || step == 0 || !step.is_multiple_of(self.every) {
            return;
        }
        if self
            .list
            .last()
            .is_some_and(|(d, _)| d.state().step >= step)
        {
            return;
        }
        self.list.push((driver.clone(), comparator.cloned()));
        if self.list.len() > self.max {
            let mut k = 0;
            self.list.retain(|_| {
                k += 1;
                k % 2 == 0
            });
        }
    }

    /// The latest copy at or before `target - context` steps, if any.
    pub fn before(&self, target: u64) -> Option<&(Driver, Option<Comparator>)> {
        let limit = target.checked_sub(self.context)?;
        self.list
            .iter()
            .rev()
            .find(|(d, _)| d.state().step <= limit)
    }
}
