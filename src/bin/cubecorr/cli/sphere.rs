//! `cubecorr sphere MESH -o OUT.ply [--json]`.

use std::path::PathBuf;

use cubecorr::mesh::io::{write_mesh, Format};
use cubecorr::mesh::validate;
use cubecorr::sphere::{sphere_map, SphereMapOptions};
use cubecorr::{Error, Progress, Result, TriMesh};

use super::common::{load, Stopwatch};

/// Arguments of `sphere`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input mesh (closed, genus zero).
    mesh: PathBuf,
    /// Output mesh with the vertices on the unit sphere (format from the extension: .ply, .obj, .off).
    #[arg(short, long)]
    output: PathBuf,
    /// Print the diagnostics as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<i32> {
    let mut clock = Stopwatch::start();
    let loaded = load(&args.mesh)?;
    let read_s = clock.lap();
    validate(&loaded.mesh)?;
    let map = sphere_map(&loaded.mesh, &SphereMapOptions::default(), &Progress::none())?;
    let total_s = clock.lap();
    let format = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .and_then(Format::from_name)
        .ok_or_else(|| Error::InvalidOption { name: "--output", message: "extension must be .ply, .obj or .off".into() })?;
    let out = TriMesh::new(map.positions.clone(), loaded.mesh.faces.clone());
    std::fs::write(&args.output, write_mesh(&out, format)?)?;
    let d = &map.diagnostics;
    if args.json {
        let v = serde_json::json!({
            "file": args.mesh.display().to_string(),
            "output": args.output.display().to_string(),
            "vertices": loaded.mesh.vertex_count(),
            "faces": loaded.mesh.face_count(),
            "read_seconds": read_s,
            "sphere_map_seconds": total_s,
            "diagnostics": d,
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON value serialises"));
    } else {
        println!("mesh:                      {} ({} vertices, {} faces)", args.mesh.display(), loaded.mesh.vertex_count(), loaded.mesh.face_count());
        println!("curvature flow steps:      {}", d.cmcf_steps_run);
        println!("inverted after flow:       {}", d.inverted_after_cmcf);
        println!("inverted final:            {}", d.inverted_final);
        println!("area distortion (flow):    {:.4}", d.area_distortion_cmcf);
        println!("area distortion (final):   {:.4}", d.area_distortion_final);
        for (stage, s) in &d.stage_seconds {
            println!("time {stage:<21} {s:.3} s");
        }
        println!("time total:                {total_s:.3} s");
        println!("wrote {}", args.output.display());
    }
    Ok(0)
}
