//! The crate's one error type.
//!
//! Every fallible function returns [`Result<T>`]. Variants are structured so that callers (the CLI, the wasm
//! API, the browser page) can show a one-line reason that names the offending indices.

use thiserror::Error as ThisError;

/// Crate-wide result alias.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in cubecorr.
#[derive(Debug, Clone, PartialEq, ThisError)]
#[non_exhaustive]
pub enum Error {
    /// A mesh file could not be parsed.
    #[error("cannot read {format} file: {message}{}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    Parse {
        /// Format name, e.g. "OBJ".
        format: &'static str,
        /// 1-based line number for text formats, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The mesh is readable but not a valid input (see [`MeshError`]).
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// A numerical method failed.
    #[error(transparent)]
    Numerical(#[from] NumericalError),
    /// An option has an invalid value.
    #[error("invalid option {name}: {message}")]
    InvalidOption {
        /// Option name as the user spells it.
        name: &'static str,
        /// Why it is invalid.
        message: String,
    },
    /// The input exceeds a configured size limit.
    #[error("input too large: {what} is {actual}, the limit is {limit}")]
    TooLarge {
        /// What was counted ("vertices", "file bytes", ...).
        what: &'static str,
        /// The size found.
        actual: u64,
        /// The configured limit.
        limit: u64,
    },
    /// The run was cancelled by the caller.
    #[error("cancelled")]
    Cancelled,
    /// File-system or other I/O failure (native only paths).
    #[error("i/o error: {0}")]
    Io(String),
    /// GPU failure (no adapter, device lost, validation error, limits).
    #[error("GPU error: {0}")]
    Gpu(String),
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// Why a mesh is not a valid closed, connected, manifold, genus-zero triangle mesh.
#[derive(Debug, Clone, PartialEq, ThisError)]
#[non_exhaustive]
pub enum MeshError {
    /// No vertices or no faces.
    #[error("empty mesh: {vertices} vertices, {faces} faces")]
    Empty {
        /// Vertex count.
        vertices: usize,
        /// Face count.
        faces: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but there are only {vertex_count} vertices")]
    IndexOutOfRange {
        /// 0-based face index.
        face: usize,
        /// The bad vertex index.
        index: usize,
        /// Number of vertices.
        vertex_count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFinite {
        /// 0-based vertex index.
        vertex: usize,
    },
    /// A face repeats a vertex or has (numerically) zero area.
    #[error("degenerate face {face} (zero area or repeated vertex){}", if *count > 1 { format!("; {count} degenerate faces in all") } else { String::new() })]
    DegenerateFace {
        /// First offending face, 0-based.
        face: usize,
        /// Number of degenerate faces.
        count: usize,
    },
    /// The same triangle appears more than once.
    #[error("duplicate face: faces {first} and {second} use the same vertices")]
    DuplicateFace {
        /// First occurrence.
        first: usize,
        /// Second occurrence.
        second: usize,
    },
    /// More than one connected component.
    #[error("{count} connected components (sizes in faces: {})", fmt_list(sizes))]
    Components {
        /// Number of components.
        count: usize,
        /// Face count of each component, largest first (at most 10 listed).
        sizes: Vec<usize>,
    },
    /// An edge is shared by more than two faces.
    #[error("non-manifold edge ({a}, {b}) shared by {faces} faces{}", if *count > 1 { format!("; {count} non-manifold edges in all") } else { String::new() })]
    NonManifoldEdge {
        /// First vertex of the edge.
        a: usize,
        /// Second vertex.
        b: usize,
        /// Number of faces on it.
        faces: usize,
        /// Number of non-manifold edges.
        count: usize,
    },
    /// Faces around a vertex do not form a single fan (a "bow tie").
    #[error("non-manifold vertex {vertex} ({fans} separate face fans){}", if *count > 1 { format!("; {count} non-manifold vertices in all") } else { String::new() })]
    NonManifoldVertex {
        /// The vertex.
        vertex: usize,
        /// Number of fans around it.
        fans: usize,
        /// Number of non-manifold vertices.
        count: usize,
    },
    /// Some vertices are not used by any face.
    #[error("vertex {first} is not used by any face{}", if *count > 1 { format!("; {count} unreferenced vertices in all") } else { String::new() })]
    UnreferencedVertices {
        /// First unreferenced vertex, 0-based.
        first: usize,
        /// Number of unreferenced vertices.
        count: usize,
    },
    /// Two faces sharing an edge orient it the same way.
    #[error("inconsistent orientation across edge ({a}, {b})")]
    InconsistentOrientation {
        /// First vertex of the edge.
        a: usize,
        /// Second vertex.
        b: usize,
    },
    /// The surface has boundary loops.
    #[error("open mesh: {} boundary loop{} (lengths in edges: {})", loops.len(), if loops.len() == 1 { "" } else { "s" }, fmt_list(loops))]
    Open {
        /// Length in edges of each boundary loop, longest first.
        loops: Vec<usize>,
    },
    /// Closed and manifold but not a topological sphere.
    #[error("not genus zero: chi = {chi}, {genus} handle{}", if *genus == 1 { "" } else { "s" })]
    NotGenusZero {
        /// Euler characteristic V - E + F.
        chi: i64,
        /// Genus (2 - chi) / 2.
        genus: i64,
    },
}

/// Why a numerical method failed.
#[derive(Debug, Clone, PartialEq, ThisError)]
#[non_exhaustive]
pub enum NumericalError {
    /// A matrix expected to be symmetric positive definite was not.
    #[error("matrix not positive definite ({context})")]
    NotPositiveDefinite {
        /// Which matrix / stage.
        context: String,
    },
    /// An iteration diverged or produced non-finite values.
    #[error("{stage} diverged: {message}")]
    Diverged {
        /// Stage name, e.g. "curvature flow".
        stage: &'static str,
        /// Details.
        message: String,
    },
    /// An iterative method did not converge in its budget.
    #[error("{stage} did not converge after {iterations} iterations (residual {residual:e})")]
    NotConverged {
        /// Stage name.
        stage: &'static str,
        /// Iterations run.
        iterations: usize,
        /// Final residual.
        residual: f64,
    },
    /// The spherical embedding has inverted triangles that could not be removed.
    #[error("{stage}: {count} inverted spherical triangles")]
    InvertedTriangles {
        /// Stage name.
        stage: &'static str,
        /// Number of inverted triangles.
        count: usize,
    },
    /// Inverted spherical triangles remain after every repair that was tried.
    #[error("{stage}: {inverted} of {faces} spherical triangles remain inverted ({detail})")]
    InvertedRemain {
        /// Stage name, e.g. "sphere untangling".
        stage: &'static str,
        /// Inverted triangles left.
        inverted: usize,
        /// Triangles of the mesh.
        faces: usize,
        /// What was tried, with its figures.
        detail: String,
    },
}

fn fmt_list(v: &[usize]) -> String {
    let mut s: Vec<String> = v.iter().take(10).map(|x| x.to_string()).collect();
    if v.len() > 10 {
        s.push(format!("... {} more", v.len() - 10));
    }
    s.join(", ")
}
