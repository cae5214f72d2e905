//! A latest-value slot shared by a writer thread and its readers: the writer
//! replaces the value, readers take the newest (a reference count, not a
//! copy). Neither side waits longer than a pointer swap, so the sim thread,
//! the hardware bridge and the UI never block each other. A leaf module: it
//! imports nothing of the crate.

use std::sync::{Arc, Mutex, PoisonError};

/// The newest value a writer published, if any.
pub struct Latest<T> {
    inner: Mutex<Option<Arc<T>>>,
}

impl<T> Default for Latest<T> {
    fn default() -> Self {
        Self {
            inner: Mutex::new(None),
        }
    }
}

impl<T> Latest<T> {
    /// A slot already holding `value`.
    pub fn new(value: T) -> Self {
        Self {
            inner: Mutex::new(Some(Arc::new(value))),
        }
    }

    /// Replace the value. A lock poisoned by a panicking reader is taken
    /// over: the slot holds plain data, never a half-written value.
    pub fn publish(&self, value: T) {
        let v = Arc::new(value);
        *self.inner.lock().unwrap_or_else(PoisonError::into_inner) = Some(v);
    }

    /// The newest value, if any.
    pub fn get(&self) -> Option<Arc<T>> {
        self.inner
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_see_the_newest_value() {
        let slot = Arc::new(Latest::default());
        assert!(slot.get().is_none());
        slot.publish(1);
        let writer = {
            let s = Arc::clone(&slot);
            std::thread::spawn(move || {
                for k in 2..=1000 {
                    s.publish(k);
                }
            })
        };
        writer.join().unwrap();
        assert_eq!(*slot.get().unwrap(), 1000);
        assert_eq!(*Latest::new(7).get().unwrap(), 7);
    }
}
