//! `cubecorr eval SRC TGT DIR [--gt identity | --gt A.vts:B.vts] [--json]`.

use std::path::{Path, PathBuf};

use cubecorr::eval::{
    border_sources_on_target, cqc_csv, cqc_svg, inconsistent_rows, ErrorSummary, GeodesicSolver, GroundTruth, HeatGeodesics,
    HeatOptions, SEED_BORDER_MARGIN, TRUTH_INCONSISTENCY,
};
use cubecorr::evaluate::{evaluate_forward_with, Evaluation};
use cubecorr::math::Vec3;
use cubecorr::nearest_point::SurfacePoint;
use cubecorr::{Error, Progress, Result};

use super::common::{load, print_json, to_json};

/// Arguments of `eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Source mesh of the match.
    source: PathBuf,
    /// Target mesh of the match.
    target: PathBuf,
    /// Directory written by `cubecorr match`.
    dir: PathBuf,
    /// Ground truth: `identity` (vertex i = vertex i) or `A.vts:B.vts` (TOSCA correspondence files).
    #[arg(long, default_value = "identity")]
    gt: String,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Geodesic distances on the target: `heat` (heat method) or `fast-marching`.
    #[arg(long, default_value = "heat")]
    geodesics: String,
}

fn parse_err(file: &Path, line: usize, message: &str) -> Error {
    Error::Parse { format: "match output", line: Some(line), message: format!("{}: {message}", file.display()) }
}

/// Reads `forward.txt`: one `face w0 w1 w2` line per source vertex.
pub fn read_points(path: &Path) -> Result<Vec<SurfacePoint>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 4 {
            return Err(parse_err(path, i + 1, "expected `face w0 w1 w2`"));
        }
        let face = f[0].parse().map_err(|_| parse_err(path, i + 1, "bad face index"))?;
        let mut bary = [0.0; 3];
        for k in 0..3 {
            bary[k] = f[k + 1].parse().map_err(|_| parse_err(path, i + 1, "bad weight"))?;
        }
        out.push(SurfacePoint { face, bary });
    }
    Ok(out)
}

/// Reads `source_sphere.txt` / `target_sphere.txt`: one `x y z` line per vertex.
pub fn read_sphere(path: &Path) -> Result<Vec<Vec3>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let v: Vec<f64> = line.split_whitespace().filter_map(|x| x.parse().ok()).collect();
        if v.len() != 3 {
            return Err(parse_err(path, i + 1, "expected `x y z`"));
        }
        out.push(Vec3::new(v[0], v[1], v[2]));
    }
    Ok(out)
}

/// Parses `--gt`.
pub fn ground_truth(spec: &str) -> Result<GroundTruth> {
    if spec == "identity" {
        return Ok(GroundTruth::Identity);
    }
    let (a, b) = spec.split_once(':').ok_or_else(|| Error::InvalidOption {
        name: "--gt",
        message: format!("expected `identity` or `A.vts:B.vts`, got `{spec}`"),
    })?;
    GroundTruth::from_vts(&std::fs::read_to_string(a)?, &std::fs::read_to_string(b)?)
}

/// Border flags (#Vs) as the seed takes them: source vertices whose ground-truth match lies in the margins
/// of the target sphere map (`target_sphere`, #Vt, grid frame).
pub fn border_flags(target_sphere: &[Vec3], truth: &GroundTruth, source_vertices: usize) -> Result<Vec<bool>> {
    border_sources_on_target(target_sphere, truth, source_vertices, SEED_BORDER_MARGIN)
}

/// Prints one summary line.
pub fn summary_line(label: &str, s: &ErrorSummary) -> String {
    format!(
        "{label:<7} n={:<6} mean {:.4}  median {:.4}  p95 {:.4}  p99 {:.4}  max {:.4}  CQC@0.025 {:.3} @0.05 {:.3} @0.10 {:.3}  area {:.4}",
        s.count, s.mean, s.median, s.p95, s.p99, s.max, s.cqc_025, s.cqc_05, s.cqc_10, s.cqc_area
    )
}

/// `nge.csv`: one `source_vertex,truth_vertex,nge` row per ground-truth correspondence (0-based vertices,
/// in the ground truth's order), to find where a map goes wrong.
fn nge_csv(e: &Evaluation) -> String {
    let c = &e.correspondences;
    let mut out = String::from("source_vertex,truth_vertex,nge\n");
    for k in 0..c.errors.len() {
        out += &format!("{},{},{:.6}\n", c.source_vertices[k], c.truth_vertices[k], c.errors[k]);
    }
    out
}

/// Writes cqc.csv, cqc_border.csv, cqc.svg and nge.csv for an evaluation into `dir`.
pub fn write_cqc(dir: &Path, e: &Evaluation) -> Result<()> {
    std::fs::write(dir.join("nge.csv"), nge_csv(e))?;
    std::fs::write(dir.join("cqc.csv"), cqc_csv(&e.cqc_all))?;
    std::fs::write(dir.join("cqc_border.csv"), cqc_csv(&e.cqc_border))?;
    std::fs::write(dir.join("cqc.svg"), cqc_svg(&[("all vertices", &e.cqc_all), ("border vertices", &e.cqc_border)]))?;
    Ok(())
}

pub fn run(args: Args) -> Result<i32> {
    let src = load(&args.source)?.mesh;
    let tgt = load(&args.target)?.mesh;
    let forward = read_points(&args.dir.join("forward.txt"))?;
    if forward.len() != src.vertex_count() {
        return Err(Error::InvalidOption {
            name: "DIR",
            message: format!("forward.txt has {} lines but the source has {} vertices", forward.len(), src.vertex_count()),
        });
    }
    if let Some((v, p)) = forward.iter().enumerate().find(|(_, p)| p.face >= tgt.face_count()) {
        return Err(Error::InvalidOption { name: "DIR", message: format!("forward.txt line {}: face {} out of range", v + 1, p.face) });
    }
    let sphere_path = args.dir.join("target_sphere.txt");
    if !sphere_path.exists() {
        return Err(Error::InvalidOption {
            name: "DIR",
            message: format!("{} is missing (written by `cubecorr match`; rerun it)", sphere_path.display()),
        });
    }
    let sphere = read_sphere(&sphere_path)?;
    if sphere.len() != tgt.vertex_count() {
        return Err(Error::InvalidOption {
            name: "DIR",
            message: format!("target_sphere.txt has {} lines but the target has {} vertices", sphere.len(), tgt.vertex_count()),
        });
    }
    let truth = ground_truth(&args.gt)?;
    let border = border_flags(&sphere, &truth, src.vertex_count())?;
    let geo: Box<dyn GeodesicSolver> = match args.geodesics.as_str() {
        "heat" => Box::new(HeatGeodesics::new(&tgt, &HeatOptions::default())?),
        "fast-marching" => Box::new(cubecorr::eval::FastMarchingGeodesics::new(&tgt)?),
        other => return Err(Error::InvalidOption { name: "--geodesics", message: format!("`{other}`: use heat or fast-marching") }),
    };
    let mut e = evaluate_forward_with(&tgt, geo.as_ref(), &forward, &border, &truth, &Progress::none())?;
    if matches!(truth, GroundTruth::Pairs { .. }) {
        let flags = inconsistent_rows(&src, &tgt, geo.as_ref(), &truth, TRUTH_INCONSISTENCY, &Progress::none())?;
        e.set_inconsistent_rows(&flags)?;
    }
    write_cqc(&args.dir, &e)?;
    if args.json {
        print_json(&to_json(&e));
    } else {
        println!("{}", summary_line("all", &e.all));
        println!("{}", summary_line("border", &e.border));
        if let Some(c) = &e.consistent {
            println!("{}", summary_line("consistent", c));
            println!(
                "consistent: without the {} ground-truth correspondences that jump more than {TRUTH_INCONSISTENCY} sqrt(area) from their neighbours'",
                e.inconsistent_rows
            );
        }
        println!("geodesics: {}", e.geodesics);
        println!("wrote {}/cqc.csv, cqc_border.csv, cqc.svg, nge.csv", args.dir.display());
    }
    Ok(0)
}
