//! `cubecorr info MESH [--json]`.

use std::path::PathBuf;

use cubecorr::mesh::validate::analyze;
use cubecorr::Result;

use super::common::load;

/// Arguments of `info`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mesh file (OBJ, OFF, PLY, STL, glTF, GLB).
    mesh: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> Result<i32> {
    let loaded = load(&args.mesh)?;
    let report = analyze(&loaded.mesh);
    let problem = report.first_error();
    if args.json {
        let mut v = serde_json::to_value(&report).map_err(|e| cubecorr::Error::Io(e.to_string()))?;
        v["file"] = args.mesh.display().to_string().into();
        v["format"] = loaded.format.name().into();
        v["repairs"] = loaded.repairs.describe().into();
        v["valid"] = problem.is_none().into();
        v["problem"] = problem.as_ref().map(|p| p.to_string()).into();
        println!("{}", serde_json::to_string_pretty(&v).expect("JSON value serialises"));
    } else {
        println!("file:                  {}", args.mesh.display());
        println!("format:                {}", loaded.format.name());
        println!("vertices:              {}", report.vertices);
        println!("faces:                 {}", report.faces);
        println!("edges:                 {}", report.edges);
        println!("components:            {}", report.components.len());
        println!(
            "boundary loops:        {}{}",
            report.boundary_loops.len(),
            if report.boundary_loops.is_empty() {
                String::new()
            } else {
                format!(" (lengths {:?})", &report.boundary_loops[..report.boundary_loops.len().min(10)])
            }
        );
        println!("non-manifold edges:    {}", report.non_manifold_edges.len());
        println!("non-manifold vertices: {}", report.non_manifold_vertices.len());
        println!("degenerate faces:      {}", report.degenerate_faces.len());
        println!("euler characteristic:  {}", report.euler_characteristic);
        match report.genus {
            Some(g) => println!("genus:                 {g}"),
            None => println!("genus:                 undefined (not a closed connected manifold)"),
        }
        println!("area:                  {:.6e}", report.area);
        if let Some(b) = &report.bounding_box {
            println!(
                "bounding box:          [{:.6}, {:.6}, {:.6}] .. [{:.6}, {:.6}, {:.6}]",
                b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
            );
        }
    }
    match problem {
        None => Ok(0),
        Some(p) => {
            eprintln!("invalid: {p}");
            Ok(1)
        }
    }
}
