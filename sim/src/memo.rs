//! Process-wide memos of deterministic results that are costly to compute and asked for
//! again and again (the workspace maps, the arm's driven start configurations): a value
//! is a pure function of its key, so whether it was found or computed never changes what
//! a caller gets, on any thread.

use std::sync::Mutex;

/// Up to `capacity` values by string key, the oldest dropped first.
pub(crate) struct Memo<T> {
    entries: Mutex<Vec<(String, T)>>,
    capacity: usize,
}

impl<T: Clone> Memo<T> {
    pub(crate) const fn new(capacity: usize) -> Self {
        Self {
            entries: Mutex::new(Vec::new()),
            capacity,
        }
    }

    /// The value for `key`, computed by `compute` (and kept) when this process has none
    /// yet. Two threads asking at once may both compute it; they get the same value. A
    /// poisoned lock only means computing again.
    pub(crate) fn get_or_try<E>(
        &self,
        key: String,
        compute: impl FnOnce() -> Result<T, E>,
    ) -> Result<T, E> {
        if let Ok(entries) = self.entries.lock()
            && let Some((_, v)) = entries.iter().find(|(k, _)| *k == key)
        {
            return Ok(v.clone());
        }
        let value = compute()?;
        if let Ok(mut entries) = self.entries.lock() {
            if entries.len() >= self.capacity {
                entries.remove(0);
            }
            entries.push((key, value.clone()));
        }
        Ok(value)
    }
}
