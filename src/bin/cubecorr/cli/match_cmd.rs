//! `cubecorr match SRC TGT -o DIR [--grid cube|equirect] [--flow auto|gpu|cpu] [--json]`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cubecorr::mesh::validate;
use cubecorr::nearest_point::SurfacePoint;
use cubecorr::pipeline::{run as run_pipeline, FlowDevice, Grid, MatchOptions, MatchResult};
use cubecorr::{Error, Progress, Result};

use super::common::{load, print_json, to_json, ProgressBar, Stopwatch};

/// Arguments of `match`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Source mesh (file or `sample:NAME`).
    source: PathBuf,
    /// Target mesh (file or `sample:NAME`).
    target: PathBuf,
    /// Output directory (created).
    #[arg(short, long)]
    output: PathBuf,
    /// Registration grid.
    #[arg(long, value_enum, default_value_t = GridArg::Cube)]
    grid: GridArg,
    /// Where the optical flow runs: `auto` (a hardware GPU when there is one, else the CPU; a GPU failure
    /// mid-run finishes on the CPU with a notice), `gpu` (any adapter, software ones included; an error when
    /// there is none or it fails) or `cpu`. Overrides `flow` in `--options`; default `auto`.
    #[arg(long, value_enum)]
    flow: Option<FlowArg>,
    /// Further options as JSON (keys of `MatchOptions`, e.g. '{"alpha":0.4,"levels":[16,32,64]}').
    #[arg(long)]
    options: Option<String>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// `--grid` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridArg {
    /// Cube map (default).
    Cube,
    /// Equirectangular grid (base method).
    Equirect,
}

impl From<GridArg> for Grid {
    fn from(g: GridArg) -> Grid {
        match g {
            GridArg::Cube => Grid::Cube,
            GridArg::Equirect => Grid::Equirect,
        }
    }
}

/// `--flow` values.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowArg {
    /// A hardware GPU when there is one, else the CPU kernel.
    Auto,
    /// Any GPU adapter (software ones included); an error without one.
    Gpu,
    /// The CPU kernel.
    Cpu,
}

impl From<FlowArg> for FlowDevice {
    fn from(f: FlowArg) -> FlowDevice {
        match f {
            FlowArg::Auto => FlowDevice::Auto,
            FlowArg::Gpu => FlowDevice::Gpu,
            FlowArg::Cpu => FlowDevice::Cpu,
        }
    }
}

/// Builds match options from `--options` JSON, `--grid` and `--flow` (when given).
pub fn options(json: Option<&str>, grid: GridArg, flow: Option<FlowArg>) -> Result<MatchOptions> {
    let mut o = MatchOptions::from_json(json.unwrap_or("{}"))?;
    o.grid = grid.into();
    if let Some(f) = flow {
        o.flow = f.into();
    }
    Ok(o)
}

/// Prints the flow device's notices on stderr, one line each (`note: ...`).
pub fn print_flow_notices(notices: &[String]) {
    for n in notices {
        eprintln!("note: {n}");
    }
}

fn write_points(path: &Path, points: &[SurfacePoint]) -> Result<()> {
    let mut s = String::with_capacity(points.len() * 40);
    for p in points {
        let _ = writeln!(s, "{} {:.17} {:.17} {:.17}", p.face, p.bary[0], p.bary[1], p.bary[2]);
    }
    Ok(std::fs::write(path, s)?)
}

fn write_indices(path: &Path, v: &[usize]) -> Result<()> {
    let mut s = String::with_capacity(v.len() * 7);
    for i in v {
        let _ = writeln!(s, "{i}");
    }
    Ok(std::fs::write(path, s)?)
}

/// Writes the files of a match into `dir`: forward.txt, forward_vertices.txt, backward.txt,
/// backward_vertices.txt, source_sphere.txt and target_sphere.txt (the sphere maps before the flow, in the
/// grid's frame: the source rotated, the target as mapped; border figures are taken on the target one) and
/// report.json.
pub fn write_result(dir: &Path, result: &MatchResult, extra: serde_json::Value) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    write_points(&dir.join("forward.txt"), &result.forward)?;
    write_indices(&dir.join("forward_vertices.txt"), &result.forward_vertices)?;
    write_points(&dir.join("backward.txt"), &result.backward)?;
    write_indices(&dir.join("backward_vertices.txt"), &result.backward_vertices)?;
    for (name, sphere) in [("source_sphere.txt", &result.source_sphere_initial), ("target_sphere.txt", &result.target_sphere_initial)] {
        let mut s = String::new();
        for p in sphere {
            let _ = writeln!(s, "{:.17} {:.17} {:.17}", p.x, p.y, p.z);
        }
        std::fs::write(dir.join(name), s)?;
    }
    let mut report = to_json(&result.report);
    if let (Some(obj), serde_json::Value::Object(extra)) = (report.as_object_mut(), extra) {
        obj.extend(extra);
    }
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&report).map_err(|e| Error::Io(e.to_string()))?)?;
    Ok(())
}

pub fn run(args: Args) -> Result<i32> {
    let mut clock = Stopwatch::start();
    let opts = options(args.options.as_deref(), args.grid, args.flow)?;
    // Read and validate both inputs first, so that an error names the mesh it is about.
    let mut meshes = Vec::with_capacity(2);
    for (role, path) in [("source", &args.source), ("target", &args.target)] {
        match load(path).and_then(|l| validate(&l.mesh).map(|_| l.mesh)) {
            Ok(m) => meshes.push(m),
            Err(e) => {
                eprintln!("error: {role} mesh {}: {e}", path.display());
                return Ok(1);
            }
        }
    }
    let tgt = meshes.pop().expect("two meshes");
    let src = meshes.pop().expect("two meshes");
    let read_s = clock.lap();
    let bar = ProgressBar::new(args.quiet || args.json);
    let cb = |stage: &str, f: f64| bar.update(stage, f);
    let result = run_pipeline(&src, &tgt, &opts, &Progress::new(&cb));
    bar.finish();
    let result = result?;
    print_flow_notices(&result.report.flow_notices);
    let total_s = clock.lap();
    let extra = serde_json::json!({
        "source": args.source.display().to_string(),
        "target": args.target.display().to_string(),
        "read_seconds": read_s,
        "total_seconds": total_s,
    });
    write_result(&args.output, &result, extra)?;
    let r = &result.report;
    if args.json {
        print_json(&to_json(r));
    } else {
        println!("source {} ({} vertices) -> target {} ({} vertices)", args.source.display(), src.vertex_count(), args.target.display(), tgt.vertex_count());
        for (i, c) in r.candidates.iter().enumerate() {
            println!(
                "candidate {i}: correlation {:.4}, angle {:6.2} deg, residual {:.4}{}",
                c.candidate.correlation,
                c.angle_degrees,
                c.residual,
                if i == r.chosen { "  <- chosen" } else { "" }
            );
        }
        let b = &r.bijectivity;
        println!(
            "bijectivity: {:.1}% of target vertices hit, {:.1}% of source vertices hit, round trip mean {:.4} max {:.4}",
            100.0 * b.target_vertices_hit,
            100.0 * b.source_vertices_hit,
            b.round_trip_mean,
            b.round_trip_max
        );
        for (s, t) in &r.stage_seconds {
            println!("time {s:<22} {t:.3} s");
        }
        let adapter = match (&r.flow_adapter, r.flow_device.as_str()) {
            (Some(a), "gpu") => format!(", adapter {a}"),
            _ => String::new(),
        };
        println!("time total                  {total_s:.3} s (flow on {}{adapter})", r.flow_device);
        println!("wrote {}", args.output.display());
    }
    Ok(0)
}
