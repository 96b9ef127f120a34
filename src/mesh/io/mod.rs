//! Reading and writing mesh files from and to bytes.
//!
//! The browser hands us bytes, so every reader takes `&[u8]`; `read_mesh_file` (native only) is a
//! convenience that reads a path. Supported formats ([`Format`]):
//!
//! | format | read | write |
//! |---|---|---|
//! | OBJ (`v`, `f a`, `f a/b`, `f a//c`, `f a/b/c`, negative indices, `\` continuations) | yes | yes |
//! | OFF (`OFF`, `COFF`, `NOFF`, `STOFF`: extra per-vertex / per-face values ignored) | yes | yes |
//! | PLY (ASCII, binary little and big endian; any scalar type; list counts of any integer type) | yes | binary little endian |
//! | STL (ASCII and binary; exact-duplicate vertices welded) | yes | no |
//! | glTF 2.0 (`.gltf` with `data:` URI buffers, `.glb`) | yes | no |
//!
//! Conventions: vertex and face order of OBJ, OFF and PLY are exactly those of the file (indices become
//! 0-based). Polygons with more than 3 vertices are fan-triangulated `(p0, p_i, p_i+1)` and counted in
//! [`Repairs::triangulated_polygons`]. Non-finite coordinates are read as they are; validation
//! ([`validate`](fn@crate::mesh::validate)) rejects them with the vertex index.
//!
//! Robustness: no reader allocates by a count found in a header (reservations are capped by what the
//! remaining bytes can hold), every loop consumes input, and malformed input of any kind (truncation,
//! wrong magic, absurd counts, bad indices, non-UTF-8 bytes) gives an [`Error`], never a panic.
//! [`ReadOptions::max_vertices`] and [`ReadOptions::max_faces`] bound the output size.

mod gltf;
mod obj;
mod off;
mod ply;
mod stl;
mod text;
mod vts;

pub use vts::read_vts;

use std::collections::HashMap;

use crate::error::{Error, MeshError, Result};
use crate::math::{triangle_area, Vec3, DEGENERATE_AREA_REL};
use crate::mesh::TriMesh;

/// A mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Wavefront OBJ (text).
    Obj,
    /// Object File Format (text).
    Off,
    /// Stanford PLY (ASCII or binary).
    Ply,
    /// Stereolithography (ASCII or binary).
    Stl,
    /// glTF 2.0 JSON (`.gltf`); buffers must be embedded as `data:` URIs.
    Gltf,
    /// glTF 2.0 binary container (`.glb`).
    Glb,
}

impl Format {
    /// Every format, in a fixed order.
    pub const ALL: [Format; 6] = [Format::Obj, Format::Off, Format::Ply, Format::Stl, Format::Gltf, Format::Glb];

    /// The format named by a file name or a bare extension (`"cat.OBJ"`, `"ply"`, `".glb"`), case-insensitive;
    /// `None` for unknown extensions.
    pub fn from_name(file_name_or_ext: &str) -> Option<Format> {
        let ext = match file_name_or_ext.rfind('.') {
            Some(i) => &file_name_or_ext[i + 1..],
            None => file_name_or_ext,
        };
        match ext.to_ascii_lowercase().as_str() {
            "obj" => Some(Format::Obj),
            "off" => Some(Format::Off),
            "ply" => Some(Format::Ply),
            "stl" => Some(Format::Stl),
            "gltf" => Some(Format::Gltf),
            "glb" => Some(Format::Glb),
            _ => None,
        }
    }

    /// Guesses the format from the content: GLB magic `glTF`, a JSON object (`{`), `ply` magic, an `OFF`
    /// header keyword, a binary STL whose size matches its triangle count or an ASCII STL starting with
    /// `solid`, or OBJ keywords (`v`, `f`, `o`, `g`, ...) on the first meaningful lines. `None` when nothing
    /// matches.
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(b"glTF") {
            return Some(Format::Glb);
        }
        let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        let trimmed = {
            let start = body.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(body.len());
            &body[start..]
        };
        if trimmed.starts_with(b"{") {
            return Some(Format::Gltf);
        }
        if body.starts_with(b"ply\n") || body.starts_with(b"ply\r") {
            return Some(Format::Ply);
        }
        if stl::is_binary_stl(bytes) {
            return Some(Format::Stl);
        }
        if trimmed.len() >= 5 && trimmed[..5].eq_ignore_ascii_case(b"solid") {
            return Some(Format::Stl);
        }
        // First meaningful lines: an OFF keyword or OBJ keywords.
        for (_, line) in text::Lines::new(body).take(1000) {
            let Some(first) = text::tokens(text::strip_comment(line)).next() else { continue };
            if off::is_off_keyword(first) {
                return Some(Format::Off);
            }
            return obj::is_obj_keyword(first).then_some(Format::Obj);
        }
        None
    }

    /// Display name used in messages: `"OBJ"`, `"OFF"`, `"PLY"`, `"STL"`, `"glTF"`, `"GLB"`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "OBJ",
            Format::Off => "OFF",
            Format::Ply => "PLY",
            Format::Stl => "STL",
            Format::Gltf => "glTF",
            Format::Glb => "GLB",
        }
    }

    /// Usual file extension without the dot: `"obj"`, `"off"`, `"ply"`, `"stl"`, `"gltf"`, `"glb"`.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Off => "off",
            Format::Ply => "ply",
            Format::Stl => "stl",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Options of [`read_mesh`].
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Largest accepted vertex count (after welding). Default 5 000 000. Larger inputs give
    /// [`Error::TooLarge`].
    pub max_vertices: usize,
    /// Largest accepted triangle count (after fan triangulation). Default 10 000 000. Larger inputs give
    /// [`Error::TooLarge`].
    pub max_faces: usize,
    /// Weld vertices with exactly equal positions (`-0.0 == 0.0`; NaN never equal) in the formats that store
    /// corners instead of shared vertices: STL (three corners per facet) and glTF (exporters split vertices
    /// at UV / normal seams). The first occurrence keeps its place, so vertex order is first-use order.
    /// Default `true`. OBJ, OFF and PLY are never welded.
    pub weld_stl: bool,
    /// Drop degenerate triangles (a repeated vertex index, or area `<= DEGENERATE_AREA_REL * mean area`)
    /// after welding; vertices are kept. Default `false` (validation then reports them).
    pub drop_degenerate_faces: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self { max_vertices: 5_000_000, max_faces: 10_000_000, weld_stl: true, drop_degenerate_faces: false }
    }
}

/// What the reader changed relative to the file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Repairs {
    /// Number of file vertices merged into an earlier vertex with the same position (STL, glTF).
    pub welded_vertices: usize,
    /// File vertex -> mesh vertex, `Some` only when it is not the identity. File vertices are the STL
    /// corners in file order (`3 * facet + corner` when every facet is a triangle) or the glTF vertices in
    /// traversal order (all primitive instances concatenated).
    pub vertex_map: Option<Vec<usize>>,
    /// Number of file polygons with more than 3 vertices that were fan-triangulated.
    pub triangulated_polygons: usize,
    /// Dropped degenerate triangles, as indices into the triangle list as read (file face order after fan
    /// triangulation; equal to the file's face index when no polygon had more than 3 vertices).
    pub dropped_faces: Vec<usize>,
}

impl Repairs {
    /// `true` when the mesh is exactly what the file contains.
    pub fn is_empty(&self) -> bool {
        self.welded_vertices == 0
            && self.vertex_map.is_none()
            && self.triangulated_polygons == 0
            && self.dropped_faces.is_empty()
    }

    /// One human-readable line per repair (empty when [`Repairs::is_empty`]).
    pub fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.welded_vertices > 0 {
            out.push(format!(
                "welded {} duplicate vertices (exactly equal positions)",
                self.welded_vertices
            ));
        }
        if self.triangulated_polygons > 0 {
            out.push(format!(
                "fan-triangulated {} polygon{} with more than 3 vertices",
                self.triangulated_polygons,
                if self.triangulated_polygons == 1 { "" } else { "s" }
            ));
        }
        if !self.dropped_faces.is_empty() {
            let shown: Vec<String> = self.dropped_faces.iter().take(10).map(|f| f.to_string()).collect();
            let more = if self.dropped_faces.len() > 10 {
                format!(", ... {} more", self.dropped_faces.len() - 10)
            } else {
                String::new()
            };
            out.push(format!(
                "dropped {} degenerate face{} ({}{})",
                self.dropped_faces.len(),
                if self.dropped_faces.len() == 1 { "" } else { "s" },
                shown.join(", "),
                more
            ));
        }
        out
    }
}

/// A mesh read from a file, with the format it was read as and the repairs applied.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedMesh {
    /// The triangle mesh (not validated: call [`validate`](fn@crate::mesh::validate)).
    pub mesh: TriMesh,
    /// The format it was read as (`Gltf` or `Glb` after the container actually found).
    pub format: Format,
    /// What was changed relative to the file.
    pub repairs: Repairs,
}

/// What a format reader hands to [`read_mesh`] before the shared repairs.
pub(crate) struct Raw {
    /// File vertices, in file order.
    pub positions: Vec<Vec3>,
    /// Triangles (after fan triangulation) in file order, indices into `positions`.
    pub faces: Vec<[usize; 3]>,
    /// Polygons with more than 3 vertices.
    pub triangulated: usize,
    /// Whether this format's vertices are corners that [`ReadOptions::weld_stl`] may weld.
    pub weldable: bool,
}

/// Reads a triangle mesh from the bytes of a file.
///
/// `format`: `None` detects it with [`Format::sniff`]. `Gltf` and `Glb` both accept either container.
///
/// # Errors
/// [`Error::Parse`] for malformed input (with the 1-based line for text formats), including face indices out
/// of range and files without triangles; [`Error::TooLarge`] when [`ReadOptions::max_vertices`] or
/// [`ReadOptions::max_faces`] is exceeded; [`Error::InvalidOption`] for a zero limit.
pub fn read_mesh(bytes: &[u8], format: Option<Format>, opts: &ReadOptions) -> Result<LoadedMesh> {
    if opts.max_vertices == 0 || opts.max_faces == 0 {
        return Err(Error::InvalidOption {
            name: if opts.max_vertices == 0 { "max_vertices" } else { "max_faces" },
            message: "must be at least 1".into(),
        });
    }
    let format = match format {
        Some(f) => f,
        None => Format::sniff(bytes).ok_or_else(|| {
            text::perr(
                "mesh",
                None,
                "unrecognised file format (expected OBJ, OFF, PLY, STL, glTF or GLB)",
            )
        })?,
    };
    let (raw, format) = match format {
        Format::Obj => (obj::read(bytes, opts)?, format),
        Format::Off => (off::read(bytes, opts)?, format),
        Format::Ply => (ply::read(bytes, opts)?, format),
        Format::Stl => (stl::read(bytes, opts)?, format),
        Format::Gltf | Format::Glb => gltf::read(bytes, opts)?,
    };
    finish(raw, format, opts)
}

/// Shared post-processing: index check, welding, degenerate-face dropping, limits.
fn finish(raw: Raw, format: Format, opts: &ReadOptions) -> Result<LoadedMesh> {
    let Raw { mut positions, mut faces, triangulated, weldable } = raw;
    let name = format.name();
    let n = positions.len();
    for (f, face) in faces.iter().enumerate() {
        for &i in face {
            if i >= n {
                return Err(text::perr(
                    name,
                    None,
                    format!("face {f} refers to vertex {i}, but there are only {n} vertices"),
                ));
            }
        }
    }
    if faces.is_empty() {
        return Err(text::perr(name, None, "no triangles in the file"));
    }
    let mut repairs = Repairs { triangulated_polygons: triangulated, ..Repairs::default() };
    if weldable && opts.weld_stl {
        let (welded, map) = weld_exact(&positions);
        if welded.len() < positions.len() {
            repairs.welded_vertices = positions.len() - welded.len();
            for face in faces.iter_mut() {
                for i in face.iter_mut() {
                    *i = map[*i];
                }
            }
            positions = welded;
            repairs.vertex_map = Some(map);
        }
    }
    text::check_limit("vertices", positions.len() as u64, opts.max_vertices)?;
    text::check_limit("faces", faces.len() as u64, opts.max_faces)?;
    if opts.drop_degenerate_faces {
        let areas: Vec<f64> = faces
            .iter()
            .map(|&[a, b, c]| triangle_area(positions[a], positions[b], positions[c]))
            .collect();
        let finite: Vec<f64> = areas.iter().copied().filter(|a| a.is_finite()).collect();
        let mean = if finite.is_empty() { 0.0 } else { finite.iter().sum::<f64>() / finite.len() as f64 };
        let threshold = DEGENERATE_AREA_REL * mean;
        let mut kept = Vec::with_capacity(faces.len());
        for (f, (&face, &area)) in faces.iter().zip(&areas).enumerate() {
            let [a, b, c] = face;
            if a == b || b == c || c == a || area <= threshold {
                repairs.dropped_faces.push(f);
            } else {
                kept.push(face);
            }
        }
        faces = kept;
    }
    Ok(LoadedMesh { mesh: TriMesh { positions, faces }, format, repairs })
}

/// Welds exactly equal positions (first occurrence first). Returns the welded positions and the map
/// old vertex -> new vertex.
fn weld_exact(positions: &[Vec3]) -> (Vec<Vec3>, Vec<usize>) {
    // `+ 0.0` turns -0.0 into +0.0 so that the two zeros weld (they compare equal).
    let key = |p: &Vec3| [(p.x + 0.0).to_bits(), (p.y + 0.0).to_bits(), (p.z + 0.0).to_bits()];
    let mut index: HashMap<[u64; 3], usize> = HashMap::with_capacity(positions.len() / 4);
    let mut out = Vec::with_capacity(positions.len() / 4);
    let mut map = Vec::with_capacity(positions.len());
    for p in positions {
        let finite = p.is_finite();
        let id = if finite {
            *index.entry(key(p)).or_insert_with(|| {
                out.push(*p);
                out.len() - 1
            })
        } else {
            out.push(*p);
            out.len() - 1
        };
        map.push(id);
    }
    (out, map)
}

/// Writes a mesh as OBJ, OFF or binary little-endian PLY.
///
/// Coordinates round-trip exactly: text formats use Rust's shortest round-trip representation of each `f64`
/// (`{:?}`), PLY stores `double`. Faces are written 1-based (OBJ) or 0-based (OFF, PLY `int` indices).
///
/// # Errors
/// [`Error::InvalidOption`] for STL, glTF and GLB (not writable); [`MeshError::IndexOutOfRange`] when a face
/// refers to a missing vertex; [`Error::TooLarge`] when PLY indices do not fit an `int`.
pub fn write_mesh(mesh: &TriMesh, format: Format) -> Result<Vec<u8>> {
    let n = mesh.positions.len();
    for (f, face) in mesh.faces.iter().enumerate() {
        for &index in face {
            if index >= n {
                return Err(MeshError::IndexOutOfRange { face: f, index, vertex_count: n }.into());
            }
        }
    }
    match format {
        Format::Obj => Ok(obj::write(mesh)),
        Format::Off => Ok(off::write(mesh)),
        Format::Ply => ply::write(mesh),
        Format::Stl | Format::Gltf | Format::Glb => Err(Error::InvalidOption {
            name: "format",
            message: format!("writing {} is not supported (use OBJ, OFF or PLY)", format.name()),
        }),
    }
}

/// Reads a mesh file from disk (native only): the format comes from the extension, or from the content when
/// the extension is unknown.
///
/// # Errors
/// [`Error::Io`] when the file cannot be read, otherwise as [`read_mesh`].
#[cfg(not(target_arch = "wasm32"))]
pub fn read_mesh_file(path: &std::path::Path, opts: &ReadOptions) -> Result<LoadedMesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    let format = path.file_name().and_then(|n| n.to_str()).and_then(Format::from_name);
    read_mesh(&bytes, format, opts)
}
