//! Helpers shared by the subcommands: reading meshes (files or built-in samples) with repair notices, a
//! stopwatch, a progress bar, JSON printing.

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::time::Instant;

use cubecorr::mesh::generate;
use cubecorr::mesh::io::{read_mesh_file, Format, LoadedMesh, ReadOptions, Repairs};
use cubecorr::{Error, Result};

/// Prefix naming a built-in sample mesh instead of a file: `sample:creature-rest`.
pub const SAMPLE_PREFIX: &str = "sample:";

/// Reads a mesh file (or `sample:NAME`) and prints one line per repair (welded vertices, triangulated
/// polygons, dropped faces) on stderr, since repairs change vertex or face indices.
pub fn load(path: &Path) -> Result<LoadedMesh> {
    let text = path.to_string_lossy();
    if let Some(name) = text.strip_prefix(SAMPLE_PREFIX) {
        let mesh = generate::sample(name).ok_or_else(|| Error::InvalidOption {
            name: "mesh",
            message: format!("unknown sample '{name}'; samples: {}", generate::sample_names().join(", ")),
        })?;
        return Ok(LoadedMesh { mesh, format: Format::Obj, repairs: Repairs::default() });
    }
    let loaded = read_mesh_file(path, &ReadOptions::default())?;
    for line in loaded.repairs.describe() {
        eprintln!("note: {}: {line}", path.display());
    }
    Ok(loaded)
}

/// Prints a JSON value on stdout.
pub fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap_or_else(|_| v.to_string()));
}

/// Converts any serialisable value to JSON.
pub fn to_json<T: serde::Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// Wall-clock stopwatch for per-stage timings.
pub struct Stopwatch(Instant);

impl Stopwatch {
    /// Starts now.
    pub fn start() -> Self {
        Self(Instant::now())
    }
    /// Seconds since start, restarting the watch.
    pub fn lap(&mut self) -> f64 {
        let s = self.0.elapsed().as_secs_f64();
        self.0 = Instant::now();
        s
    }
}

/// A one-line progress bar on stderr, drawn only when stderr is a terminal.
pub struct ProgressBar {
    enabled: bool,
    last: std::cell::Cell<(usize, i32)>,
}

impl ProgressBar {
    /// A bar that draws when stderr is a terminal and `quiet` is false.
    pub fn new(quiet: bool) -> Self {
        Self { enabled: !quiet && std::io::stderr().is_terminal(), last: std::cell::Cell::new((usize::MAX, -1)) }
    }

    /// The callback for [`cubecorr::Progress::new`].
    pub fn update(&self, stage: &str, fraction: f64) -> bool {
        if self.enabled {
            let pct = (fraction * 100.0).round() as i32;
            let key = (stage.len() ^ stage.as_bytes().first().copied().unwrap_or(0) as usize, pct);
            if key != self.last.get() {
                self.last.set(key);
                let width = 30usize;
                let filled = ((fraction * width as f64).round() as usize).min(width);
                eprint!("\r\x1b[2K{:<28} [{}{}] {:>3}%", stage, "#".repeat(filled), "-".repeat(width - filled), pct);
                let _ = std::io::stderr().flush();
            }
        }
        true
    }

    /// Clears the bar line.
    pub fn finish(&self) {
        if self.enabled {
            eprint!("\r\x1b[2K");
            let _ = std::io::stderr().flush();
        }
    }
}
