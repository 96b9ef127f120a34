//! Shared by the laboratories (`mod common;`): where the development data are and how pair names are read.
//! Not an example itself (cargo only builds `examples/*.rs` and `examples/*/main.rs`).

use cubecorr::eval::GroundTruth;
use cubecorr::mesh::io::{read_mesh_file, ReadOptions};
use cubecorr::TriMesh;

/// A path under ../shared/data.
pub fn data(p: &str) -> String {
    format!("{}/../shared/data/{p}", env!("CARGO_MANIFEST_DIR"))
}

/// A mesh by name: a built-in sample (`creature-walk`), the generated creature at a resolution
/// (`creature-walk@200`, `creature-sit@200`), a Sumner pose (`cat-01`) or a TOSCA-5k shape (`david0`).
pub fn load(name: &str) -> TriMesh {
    if let Some(m) = cubecorr::mesh::generate::sample(name) {
        return m;
    }
    if let Some((pose_name, res)) = name.split_once('@') {
        use cubecorr::mesh::generate::{creature, pose, CreatureParams, Pose};
        let params = CreatureParams::default();
        let rest = creature(&params, res.parse().expect("resolution"));
        let p = if pose_name.ends_with("sit") { Pose::sit() } else { Pose::walk() };
        return pose(&rest, &params, &p);
    }
    let path = if name.contains('-') { data(&format!("sumner/{name}.obj")) } else { data(&format!("tosca5k/{name}.off")) };
    read_mesh_file(std::path::Path::new(&path), &ReadOptions::default()).unwrap_or_else(|e| panic!("{path}: {e}")).mesh
}

/// The ground truth of a pair: the identity for Sumner and generated names (same connectivity), the
/// `.vts` files for TOSCA. (Not every laboratory reads the ground truth.)
#[allow(dead_code)]
pub fn truth(a: &str, b: &str) -> GroundTruth {
    if a.contains('-') {
        return GroundTruth::Identity;
    }
    let rd = |n: &str| std::fs::read_to_string(data(&format!("tosca5k/corres/{n}.vts"))).unwrap();
    GroundTruth::from_vts(&rd(a), &rd(b)).unwrap()
}

/// Both meshes of the pair `a -> b` and their preparations ([`cubecorr::pipeline::prepare_pair`] with
/// `opts`), or `None` when a preparation fails (printed as a skipped pair).
#[allow(dead_code)]
pub fn load_prepared(
    a: &str,
    b: &str,
    opts: &cubecorr::pipeline::MatchOptions,
) -> Option<(TriMesh, TriMesh, cubecorr::pipeline::PreparedShape, cubecorr::pipeline::PreparedShape)> {
    let (ms, mt) = (load(a), load(b));
    match cubecorr::pipeline::prepare_pair(&ms, &mt, opts, &cubecorr::Progress::none()) {
        Ok((src, tgt)) => Some((ms, mt, src, tgt)),
        Err(e) => {
            println!("{a} -> {b}: skipped ({e})");
            None
        }
    }
}

/// The alignment's rotation candidates of a prepared pair, as the pipeline computes them: the coarsest
/// `opts.align_channels` channels, `opts.bandwidth`, at most `opts.max_candidates`, best first.
#[allow(dead_code)]
pub fn alignment_candidates(
    src: &cubecorr::pipeline::PreparedShape,
    tgt: &cubecorr::pipeline::PreparedShape,
    opts: &cubecorr::pipeline::MatchOptions,
) -> Vec<cubecorr::align::RotationCandidate> {
    use cubecorr::align::{rotation_candidates_multi, AlignOptions};
    let na = opts.align_channels.min(src.channels.len());
    let sa: Vec<&[f64]> = src.channels[..na].iter().map(|c| c.as_slice()).collect();
    let ta: Vec<&[f64]> = tgt.channels[..na].iter().map(|c| c.as_slice()).collect();
    let al = AlignOptions { bandwidth: opts.bandwidth, max_candidates: opts.max_candidates, ..AlignOptions::default() };
    rotation_candidates_multi(&src.sphere, &src.mesh.faces, &sa, &tgt.sphere, &tgt.mesh.faces, &ta, &al, &cubecorr::Progress::none())
        .expect("rotation candidates")
}
