//! A wall clock that works natively and in the browser (for per-stage timings in reports).

/// Seconds since an arbitrary origin: `std::time::Instant` natively, `Date.now()` on wasm32.
pub fn now_seconds() -> f64 {
    #[cfg(not(target_arch = "wasm32"))]
    {
        use std::sync::OnceLock;
        use std::time::Instant;
        static ORIGIN: OnceLock<Instant> = OnceLock::new();
        ORIGIN.get_or_init(Instant::now).elapsed().as_secs_f64()
    }
    #[cfg(target_arch = "wasm32")]
    {
        js_sys::Date::now() / 1000.0
    }
}

/// Collects `(stage, seconds)` pairs.
#[derive(Debug, Clone, Default)]
pub struct StageTimer {
    last: f64,
    /// Recorded stages in order.
    pub stages: Vec<(String, f64)>,
}

impl StageTimer {
    /// Starts timing now.
    pub fn start() -> Self {
        Self { last: now_seconds(), stages: Vec::new() }
    }

    /// Records the time since the previous mark (or the start) under `stage`.
    pub fn mark(&mut self, stage: &str) {
        let t = now_seconds();
        self.stages.push((stage.to_string(), t - self.last));
        self.last = t;
    }
}
