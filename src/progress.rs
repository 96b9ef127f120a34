//! Progress reporting and cancellation for long-running stages.
//!
//! Every long computation takes a `&Progress`. It calls [`Progress::report`] with a stage name and the
//! fraction of that stage done (0..=1); the callback returns `false` to cancel, which surfaces as
//! [`Error::Cancelled`] from the computation.

use crate::{Error, Result};

/// A progress callback: `(stage, fraction) -> keep_going`.
pub type ProgressCallback<'a> = dyn Fn(&str, f64) -> bool + 'a;

/// A progress sink with cancellation. `Progress::none()` ignores reports and never cancels.
#[derive(Clone, Copy, Default)]
pub struct Progress<'a> {
    callback: Option<&'a ProgressCallback<'a>>,
}

impl<'a> Progress<'a> {
    /// A sink that ignores everything and never cancels.
    pub fn none() -> Self {
        Self { callback: None }
    }

    /// Wraps a callback `(stage, fraction) -> keep_going`.
    pub fn new(callback: &'a ProgressCallback<'a>) -> Self {
        Self { callback: Some(callback) }
    }

    /// Reports that `stage` is `fraction` (clamped to 0..=1) done.
    ///
    /// # Errors
    /// [`Error::Cancelled`] when the callback asks to stop.
    pub fn report(&self, stage: &str, fraction: f64) -> Result<()> {
        match self.callback {
            Some(cb) if !cb(stage, fraction.clamp(0.0, 1.0)) => Err(Error::Cancelled),
            _ => Ok(()),
        }
    }
}

impl std::fmt::Debug for Progress<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress").field("has_callback", &self.callback.is_some()).finish()
    }
}
