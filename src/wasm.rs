//! The wasm-bindgen API used by the browser application (`www/`). wasm32 only.
//!
//! The contract is documented in `docs/wasm-api.md`. Every fallible export returns `Result<_, JsError>`
//! whose message is the crate error's one-line reason; a panic hook logs to the console if a panic ever
//! happens (none is expected: all input errors are `Err`).

use wasm_bindgen::prelude::*;

use crate::mesh::io::{read_mesh, write_mesh, Format, ReadOptions};
use crate::mesh::validate::{analyze, MeshReport};
use crate::mesh::generate;
use crate::eval::{border_sources_on_target, cqc_csv, cqc_svg, GroundTruth, SEED_BORDER_MARGIN};
use crate::evaluate::{evaluate_forward, Evaluation as EvalResult};
use crate::math::Vec3;
use crate::mesh::io::read_vts;
use crate::nearest_point::SurfacePoint;
use crate::pipeline::{self, MatchOptions};
use crate::{Error, Progress, TriMesh};

fn js_err(e: Error) -> JsError {
    JsError::new(&e.to_string())
}

#[wasm_bindgen(start)]
fn start() {
    console_error_panic_hook::set_once();
}

/// The crate version.
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

/// The sample pair the demo opens with (two poses of the generated creature, identical connectivity).
pub const SAMPLE_PAIR: [&str; 2] = ["creature-walk", "creature-sit"];

/// Names of the built-in sample meshes.
#[wasm_bindgen(js_name = sampleNames)]
pub fn sample_names() -> Vec<String> {
    generate::sample_names().iter().map(|s| s.to_string()).collect()
}

/// The two sample names the demo opens with: `[source, target]`.
#[wasm_bindgen(js_name = samplePair)]
pub fn sample_pair() -> Vec<String> {
    SAMPLE_PAIR.iter().map(|s| s.to_string()).collect()
}

/// A validated closed genus-zero mesh.
#[wasm_bindgen]
pub struct Mesh {
    mesh: TriMesh,
    report: MeshReport,
    repairs: Vec<String>,
}

impl Mesh {
    fn checked(mesh: TriMesh, repairs: Vec<String>) -> Result<Mesh, JsError> {
        let report = analyze(&mesh);
        if let Some(problem) = report.first_error() {
            return Err(JsError::new(&problem.to_string()));
        }
        Ok(Mesh { mesh, report, repairs })
    }
}

#[wasm_bindgen]
impl Mesh {
    /// Reads and validates a mesh file (format from the file name, else from the content).
    #[wasm_bindgen(js_name = fromBytes)]
    pub fn from_bytes(bytes: &[u8], file_name: &str) -> Result<Mesh, JsError> {
        let loaded = read_mesh(bytes, Format::from_name(file_name), &ReadOptions::default()).map_err(js_err)?;
        Mesh::checked(loaded.mesh, loaded.repairs.describe())
    }

    /// A built-in sample mesh by name (see `sampleNames()`).
    pub fn sample(name: &str) -> Result<Mesh, JsError> {
        let mesh = generate::sample(name).ok_or_else(|| JsError::new(&format!("unknown sample mesh '{name}'")))?;
        Mesh::checked(mesh, Vec::new())
    }

    /// Number of vertices.
    #[wasm_bindgen(getter, js_name = vertexCount)]
    pub fn vertex_count(&self) -> usize {
        self.mesh.vertex_count()
    }

    /// Number of faces.
    #[wasm_bindgen(getter, js_name = faceCount)]
    pub fn face_count(&self) -> usize {
        self.mesh.face_count()
    }

    /// Vertex positions as `f32`, #V*3, model units.
    pub fn positions(&self) -> Vec<f32> {
        self.mesh.positions.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
    }

    /// Triangle indices, #F*3.
    pub fn indices(&self) -> Vec<u32> {
        self.mesh.faces.iter().flat_map(|f| f.map(|i| i as u32)).collect()
    }

    /// The validation report and repairs as JSON.
    #[wasm_bindgen(js_name = infoJson)]
    pub fn info_json(&self) -> String {
        let mut v = serde_json::to_value(&self.report).unwrap_or_default();
        v["repairs"] = self.repairs.clone().into();
        v.to_string()
    }

    /// Writes the mesh as `"obj"`, `"off"` or `"ply"` (binary little endian).
    #[wasm_bindgen(js_name = toBytes)]
    pub fn to_bytes(&self, format: &str) -> Result<Vec<u8>, JsError> {
        let f = Format::from_name(format).ok_or_else(|| JsError::new(&format!("unknown format '{format}'")))?;
        write_mesh(&self.mesh, f).map_err(js_err)
    }
}

/// A dense correspondence between a source and a target mesh (both directions).
#[wasm_bindgen]
pub struct Correspondence {
    forward: Vec<SurfacePoint>,
    forward_vertices: Vec<usize>,
    backward: Vec<SurfacePoint>,
    backward_vertices: Vec<usize>,
    source_sphere: Vec<Vec3>,
    target_sphere: Vec<Vec3>,
    report: String,
}

fn faces_of(points: &[SurfacePoint]) -> Vec<u32> {
    points.iter().map(|p| p.face as u32).collect()
}

fn bary_of(points: &[SurfacePoint]) -> Vec<f64> {
    points.iter().flat_map(|p| p.bary).collect()
}

fn points_from(faces: &[u32], bary: &[f64], face_count: usize, what: &str) -> Result<Vec<SurfacePoint>, JsError> {
    if bary.len() != 3 * faces.len() {
        return Err(JsError::new(&format!("{what}: {} faces but {} weights (need 3 per face)", faces.len(), bary.len())));
    }
    faces
        .iter()
        .enumerate()
        .map(|(i, &f)| {
            let b = [bary[3 * i], bary[3 * i + 1], bary[3 * i + 2]];
            if f as usize >= face_count || b.iter().any(|w| !w.is_finite()) {
                return Err(JsError::new(&format!("{what}: entry {i} is invalid (face {f}, weights {b:?})")));
            }
            Ok(SurfacePoint { face: f as usize, bary: b })
        })
        .collect()
}

fn corner_vertex(mesh: &TriMesh, p: &SurfacePoint) -> usize {
    let k = (0..3).max_by(|&a, &b| p.bary[a].total_cmp(&p.bary[b])).unwrap_or(0);
    mesh.faces[p.face][k]
}

#[wasm_bindgen]
impl Correspondence {
    /// #Vs target faces of the forward map.
    #[wasm_bindgen(js_name = forwardFaces)]
    pub fn forward_faces(&self) -> Vec<u32> {
        faces_of(&self.forward)
    }
    /// #Vs*3 barycentric weights of the forward map.
    #[wasm_bindgen(js_name = forwardBary)]
    pub fn forward_bary(&self) -> Vec<f64> {
        bary_of(&self.forward)
    }
    /// #Vs nearest target vertices.
    #[wasm_bindgen(js_name = forwardVertices)]
    pub fn forward_vertices(&self) -> Vec<u32> {
        self.forward_vertices.iter().map(|&v| v as u32).collect()
    }
    /// #Vt source faces of the backward map.
    #[wasm_bindgen(js_name = backwardFaces)]
    pub fn backward_faces(&self) -> Vec<u32> {
        faces_of(&self.backward)
    }
    /// #Vt*3 barycentric weights of the backward map.
    #[wasm_bindgen(js_name = backwardBary)]
    pub fn backward_bary(&self) -> Vec<f64> {
        bary_of(&self.backward)
    }
    /// #Vt nearest source vertices.
    #[wasm_bindgen(js_name = backwardVertices)]
    pub fn backward_vertices(&self) -> Vec<u32> {
        self.backward_vertices.iter().map(|&v| v as u32).collect()
    }
    /// #Vs*3 source sphere positions (after the chosen rotation, before the flow, in the grid's frame);
    /// empty for a correspondence rebuilt from arrays without them.
    #[wasm_bindgen(js_name = sourceSphere)]
    pub fn source_sphere(&self) -> Vec<f64> {
        self.source_sphere.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
    }
    /// #Vt*3 target sphere positions (before the flow, in the grid's frame), on which the seed's border
    /// vertices are taken; empty for a correspondence rebuilt from arrays without them.
    #[wasm_bindgen(js_name = targetSphere)]
    pub fn target_sphere(&self) -> Vec<f64> {
        self.target_sphere.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
    }
    /// The run's report (options, stage seconds, rotation, bijectivity, flow device) as JSON.
    #[wasm_bindgen(js_name = reportJson)]
    pub fn report_json(&self) -> String {
        self.report.clone()
    }

    /// Rebuilds a correspondence from saved arrays (session files). Nearest vertices are taken as the
    /// corner with the largest weight; `source_sphere` (#Vs*3) and `target_sphere` (#Vt*3) may be empty
    /// (border figures are then left empty).
    #[wasm_bindgen(js_name = fromArrays)]
    #[allow(clippy::too_many_arguments)]
    pub fn from_arrays(
        forward_faces: &[u32],
        forward_bary: &[f64],
        backward_faces: &[u32],
        backward_bary: &[f64],
        source_sphere: &[f64],
        target_sphere: &[f64],
        src: &Mesh,
        tgt: &Mesh,
    ) -> Result<Correspondence, JsError> {
        let forward = points_from(forward_faces, forward_bary, tgt.mesh.face_count(), "forward map")?;
        let backward = points_from(backward_faces, backward_bary, src.mesh.face_count(), "backward map")?;
        if forward.len() != src.mesh.vertex_count() || backward.len() != tgt.mesh.vertex_count() {
            return Err(JsError::new(&format!(
                "map sizes {} / {} do not match the meshes ({} / {} vertices)",
                forward.len(),
                backward.len(),
                src.mesh.vertex_count(),
                tgt.mesh.vertex_count()
            )));
        }
        let sphere: Vec<Vec3> = source_sphere.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        if !sphere.is_empty() && sphere.len() != forward.len() {
            return Err(JsError::new("source sphere size does not match the source mesh"));
        }
        let target_sphere: Vec<Vec3> = target_sphere.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        if !target_sphere.is_empty() && target_sphere.len() != backward.len() {
            return Err(JsError::new("target sphere size does not match the target mesh"));
        }
        Ok(Correspondence {
            forward_vertices: forward.iter().map(|p| corner_vertex(&tgt.mesh, p)).collect(),
            backward_vertices: backward.iter().map(|p| corner_vertex(&src.mesh, p)).collect(),
            forward,
            backward,
            source_sphere: sphere,
            target_sphere,
            report: "{}".into(),
        })
    }
}

fn progress_callback(on_progress: &js_sys::Function) -> impl Fn(&str, f64) -> bool + '_ {
    move |stage: &str, fraction: f64| {
        match on_progress.call2(&JsValue::NULL, &JsValue::from_str(stage), &JsValue::from_f64(fraction)) {
            Ok(v) => v.as_bool() != Some(false),
            Err(_) => true,
        }
    }
}

fn correspondence(r: pipeline::MatchResult) -> Correspondence {
    Correspondence {
        report: serde_json::to_string(&r.report).unwrap_or_else(|_| "{}".into()),
        forward: r.forward,
        forward_vertices: r.forward_vertices,
        backward: r.backward,
        backward_vertices: r.backward_vertices,
        source_sphere: r.source_sphere_initial,
        target_sphere: r.target_sphere_initial,
    }
}

/// Matches `src` to `tgt` (synchronous: run it in a Web Worker) with the flow on the CPU: `flow: auto` runs
/// on the CPU here (the report's `flow_notices` says so) and `flow: gpu` is refused (use
/// `matchMeshesAsync`). `options_json`: `MatchOptions` keys (`{}` for defaults). `on_progress(stage,
/// fraction)` returning `false` cancels (the call then throws "cancelled").
#[wasm_bindgen(js_name = matchMeshes)]
pub fn match_meshes(src: &Mesh, tgt: &Mesh, options_json: &str, on_progress: &js_sys::Function) -> Result<Correspondence, JsError> {
    let options = MatchOptions::from_json(options_json).map_err(js_err)?;
    let cb = progress_callback(on_progress);
    let r = pipeline::run(&src.mesh, &tgt.mesh, &options, &Progress::new(&cb)).map_err(js_err)?;
    Ok(correspondence(r))
}

/// Whether a WebGPU adapter and device can be had here (`navigator.gpu` present and an adapter granted,
/// software adapters such as SwiftShader included). Resolves to `false`, never rejects.
#[wasm_bindgen(js_name = gpuAvailable)]
pub async fn gpu_available() -> bool {
    #[cfg(feature = "gpu")]
    {
        crate::optical_flow::gpu::GpuContext::new().await.is_ok()
    }
    #[cfg(not(feature = "gpu"))]
    {
        false
    }
}

/// Matches `src` to `tgt` like `matchMeshes`, with the flow on WebGPU as `options.flow` says: `auto` (the
/// default) a hardware adapter, else the CPU (the report's `flow_notices` says why); `gpu` any adapter
/// (SwiftShader included), rejecting when there is none or the GPU fails; `cpu` the CPU kernel. Under
/// `auto` a GPU failure mid-run finishes the run on the CPU from the same state, with a notice. The
/// report's `flow_device` says where the flow ran. Returns a `Promise<Correspondence>`; `on_progress(stage,
/// fraction)` returning `false` cancels (the promise then rejects with "cancelled"). The meshes are copied
/// when the call starts, so they may be freed or replaced while it runs.
#[wasm_bindgen(js_name = matchMeshesAsync)]
pub fn match_meshes_async(src: &Mesh, tgt: &Mesh, options_json: &str, on_progress: &js_sys::Function) -> js_sys::Promise {
    let (source, target) = (src.mesh.clone(), tgt.mesh.clone());
    let options = MatchOptions::from_json(options_json);
    let on_progress = on_progress.clone();
    wasm_bindgen_futures::future_to_promise(async move {
        let options = options.map_err(|e| JsValue::from(js_err(e)))?;
        let cb = progress_callback(&on_progress);
        let progress = Progress::new(&cb);
        match pipeline::run_async(&source, &target, &options, &progress).await {
            Ok(r) => Ok(JsValue::from(correspondence(r))),
            Err(e) => Err(JsValue::from(js_err(e))),
        }
    })
}

/// Errors of a correspondence against a ground truth.
#[wasm_bindgen]
pub struct Evaluation {
    inner: EvalResult,
}

#[wasm_bindgen]
impl Evaluation {
    /// #Vs normalised geodesic errors, NaN where there is no ground truth.
    #[wasm_bindgen(js_name = perVertexError)]
    pub fn per_vertex_error(&self) -> Vec<f64> {
        self.inner.per_vertex.clone()
    }
    /// Summary over all vertices, plus `border` over border vertices, as JSON.
    #[wasm_bindgen(js_name = summaryJson)]
    pub fn summary_json(&self) -> String {
        let mut v = serde_json::to_value(self.inner.all).unwrap_or_default();
        v["border"] = serde_json::to_value(self.inner.border).unwrap_or_default();
        v["geodesics"] = self.inner.geodesics.into();
        v.to_string()
    }
    /// CQC curves (all and border vertices) as an SVG document.
    #[wasm_bindgen(js_name = cqcSvg)]
    pub fn cqc_svg(&self) -> String {
        cqc_svg(&[("all vertices", &self.inner.cqc_all), ("border vertices", &self.inner.cqc_border)])
    }
    /// CQC curve over all vertices as CSV.
    #[wasm_bindgen(js_name = cqcCsv)]
    pub fn cqc_csv(&self) -> String {
        cqc_csv(&self.inner.cqc_all)
    }
}

/// Evaluates the forward map of `corr` with heat-method geodesics on `tgt`. Ground truth: both lists
/// undefined = identity (needs equal vertex counts), else 0-based `gt_src[k] <-> gt_tgt[k]`.
#[wasm_bindgen]
pub fn evaluate(
    src: &Mesh,
    tgt: &Mesh,
    corr: &Correspondence,
    gt_src: Option<Vec<u32>>,
    gt_tgt: Option<Vec<u32>>,
) -> Result<Evaluation, JsError> {
    let truth = match (gt_src, gt_tgt) {
        (None, None) => GroundTruth::Identity,
        (Some(a), Some(b)) => GroundTruth::Pairs {
            src: a.into_iter().map(|v| v as usize).collect(),
            tgt: b.into_iter().map(|v| v as usize).collect(),
        },
        _ => return Err(JsError::new("ground truth needs both the source and the target list")),
    };
    if corr.forward.len() != src.mesh.vertex_count() {
        return Err(JsError::new("the correspondence does not belong to this source mesh"));
    }
    // Border vertices as the seed takes them: sources whose true match lies in the target grid's margins.
    let border = if corr.target_sphere.len() == tgt.mesh.vertex_count() {
        border_sources_on_target(&corr.target_sphere, &truth, corr.forward.len(), SEED_BORDER_MARGIN).map_err(js_err)?
    } else {
        vec![false; corr.forward.len()]
    };
    let inner = evaluate_forward(&tgt.mesh, &corr.forward, &border, &truth, &Progress::none()).map_err(js_err)?;
    Ok(Evaluation { inner })
}

/// Parses a TOSCA `.vts` file (1-based indices) into 0-based indices.
#[wasm_bindgen(js_name = parseVts)]
pub fn parse_vts(bytes: &[u8]) -> Result<Vec<u32>, JsError> {
    Ok(read_vts(bytes).map_err(js_err)?.into_iter().map(|v| v as u32).collect())
}

/// The source connectivity placed on the target surface by the forward map, as `"obj"`, `"ply"` or `"off"`.
#[wasm_bindgen(js_name = correspondedMesh)]
pub fn corresponded_mesh(src: &Mesh, tgt: &Mesh, corr: &Correspondence, format: &str) -> Result<Vec<u8>, JsError> {
    if corr.forward.len() != src.mesh.vertex_count() {
        return Err(JsError::new("the correspondence does not belong to this source mesh"));
    }
    let positions = corr
        .forward
        .iter()
        .map(|p| {
            let [a, b, c] = tgt.mesh.corners(p.face);
            a * p.bary[0] + b * p.bary[1] + c * p.bary[2]
        })
        .collect();
    let mesh = TriMesh::new(positions, src.mesh.faces.clone());
    let f = Format::from_name(format).ok_or_else(|| JsError::new(&format!("unknown format '{format}'")))?;
    write_mesh(&mesh, f).map_err(js_err)
}
