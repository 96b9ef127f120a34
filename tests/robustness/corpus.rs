//! The corpus of bad (and a few good) inputs shared by `tests/robustness.rs` and `tests/cli.rs`.
//!
//! Every case is a `TriMesh` with the error validation must give, plus byte-level cases (truncation, wrong
//! magic, absurd header counts, empty, random) built from the writable encodings of those meshes.

#![allow(dead_code)]

use cubecorr::math::Vec3;
use cubecorr::mesh::generate::{double_torus, icosphere, torus};
use cubecorr::mesh::io::{write_mesh, Format};
use cubecorr::{MeshError, TriMesh};

/// What reading and validating a case must give.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Expect {
    /// A valid closed genus-zero manifold.
    Valid,
    /// This `MeshError` variant (by name, see [`variant`]) from validation; `keyword` must appear in the
    /// one-line message.
    Invalid { variant: &'static str, keyword: &'static str },
    /// The reader itself refuses (an `Error::Parse` whose message contains `keyword`) in every format that can
    /// express the case; `variant` is what validation of the in-memory mesh gives.
    Unreadable { variant: &'static str, keyword: &'static str },
}

/// Name of a `MeshError` variant.
pub fn variant(e: &MeshError) -> &'static str {
    match e {
        MeshError::Empty { .. } => "Empty",
        MeshError::IndexOutOfRange { .. } => "IndexOutOfRange",
        MeshError::NonFinite { .. } => "NonFinite",
        MeshError::DegenerateFace { .. } => "DegenerateFace",
        MeshError::DuplicateFace { .. } => "DuplicateFace",
        MeshError::Components { .. } => "Components",
        MeshError::NonManifoldEdge { .. } => "NonManifoldEdge",
        MeshError::NonManifoldVertex { .. } => "NonManifoldVertex",
        MeshError::UnreferencedVertices { .. } => "UnreferencedVertices",
        MeshError::InconsistentOrientation { .. } => "InconsistentOrientation",
        MeshError::Open { .. } => "Open",
        MeshError::NotGenusZero { .. } => "NotGenusZero",
        _ => "other",
    }
}

/// One mesh case.
#[derive(Clone, Debug)]
pub struct Case {
    /// File-name friendly name.
    pub name: &'static str,
    /// The mesh.
    pub mesh: TriMesh,
    /// What must happen.
    pub expect: Expect,
    /// Whether the corner formats (STL) can express the case (an unused vertex cannot be stored in STL).
    pub stl: bool,
}

impl Case {
    /// The encodings of this case that can express it (see [`encodings`]).
    pub fn encodings(&self) -> Vec<Encoded> {
        encodings(&self.mesh).into_iter().filter(|e| self.stl || e.format != Format::Stl).collect()
    }
}

/// The regular tetrahedron-like corner tetrahedron, CCW outward.
pub fn tetrahedron() -> TriMesh {
    TriMesh::new(
        vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, 1.0)],
        vec![[0, 2, 1], [0, 3, 2], [0, 1, 3], [1, 2, 3]],
    )
}

/// Disjoint union (the second mesh's indices shifted).
pub fn union(a: &TriMesh, b: &TriMesh) -> TriMesh {
    let n = a.positions.len();
    let mut m = a.clone();
    m.positions.extend_from_slice(&b.positions);
    m.faces.extend(b.faces.iter().map(|f| [f[0] + n, f[1] + n, f[2] + n]));
    m
}

fn translated(m: &TriMesh, d: Vec3) -> TriMesh {
    m.transformed(|p| p + d)
}

fn invalid(variant: &'static str, keyword: &'static str) -> Expect {
    Expect::Invalid { variant, keyword }
}

/// Every mesh case: the named classes of the robustness brief.
pub fn cases() -> Vec<Case> {
    let tet = tetrahedron();
    let mut v = Vec::new();
    let mut push = |name, mesh, expect| v.push(Case { name, mesh, expect, stl: name != "unreferenced_vertex" });

    push("tetrahedron", tet.clone(), Expect::Valid);
    push("icosphere2", icosphere(2), Expect::Valid);

    let mut m = tet.clone();
    m.faces[3] = [1, 2, 7];
    push("index_out_of_range", m, Expect::Unreadable { variant: "IndexOutOfRange", keyword: "refers to vertex" });

    let mut m = tet.clone();
    m.positions[2].y = f64::NAN;
    push("nan_coordinate", m, invalid("NonFinite", "vertex 2 has a non-finite coordinate"));

    let mut m = tet.clone();
    m.positions[3].z = f64::INFINITY;
    push("inf_coordinate", m, invalid("NonFinite", "vertex 3 has a non-finite coordinate"));

    let mut m = tet.clone();
    m.faces.push([2, 3, 1]); // face 3 again, rotated
    push("duplicate_face", m, invalid("DuplicateFace", "duplicate face"));

    // A fin: a third face on edge (0, 1).
    let mut m = tet.clone();
    m.positions.push(Vec3::new(0.5, -1.0, -0.5));
    m.faces.push([0, 1, 4]);
    push("non_manifold_edge", m, invalid("NonManifoldEdge", "non-manifold edge (0, 1)"));

    // Two tetrahedra touching at one vertex (a bow tie of two closed fans).
    let mut b = translated(&tet, Vec3::new(-1.0, -1.0, -1.0));
    b.positions[3] = Vec3::ZERO; // its apex is vertex 0 of the first one
    let mut m = union(&tet, &b);
    for f in m.faces.iter_mut().skip(4) {
        for i in f.iter_mut() {
            if *i == 7 {
                *i = 0;
            }
        }
    }
    m.positions.pop(); // vertex 7 is now unused: drop it (it is the last)
    push("non_manifold_vertex", m, invalid("NonManifoldVertex", "non-manifold vertex 0"));

    let mut m = tet.clone();
    m.faces.pop();
    push("open_mesh", m, invalid("Open", "open mesh"));

    push(
        "two_components",
        union(&tet, &translated(&tet, Vec3::new(3.0, 0.0, 0.0))),
        invalid("Components", "2 connected components"),
    );
    push("torus", torus(1.0, 0.35, 24, 12), invalid("NotGenusZero", "1 handle"));
    push("double_torus", double_torus(20), invalid("NotGenusZero", "2 handles"));

    // Vertex 3 on the segment 0-1: face (0, 1, 3) has zero area.
    let mut m = tet.clone();
    m.positions[3] = Vec3::new(0.5, 0.0, 0.0);
    push("zero_area_face", m, invalid("DegenerateFace", "degenerate face 2"));

    let mut m = tet.clone();
    m.faces[1] = [0, 3, 3];
    push("repeated_index_face", m, invalid("DegenerateFace", "degenerate face 1"));

    let m = TriMesh::new((0..4).map(|i| Vec3::new(i as f64, 0.0, 0.0)).collect(), tet.faces.clone());
    push("collinear", m, invalid("DegenerateFace", "degenerate face"));

    let mut m = tet.clone();
    m.positions.push(Vec3::new(5.0, 5.0, 5.0));
    push("unreferenced_vertex", m, invalid("UnreferencedVertices", "vertex 4 is not used"));

    let mut m = tet.clone();
    m.faces[2] = [0, 3, 1];
    push("flipped_face", m, invalid("InconsistentOrientation", "inconsistent orientation"));
    v
}

// ---------------------------------------------------------------------------------------------------------
// Encodings.

/// Binary little-endian STL of a mesh (f32 corners; no normals).
pub fn stl_binary(m: &TriMesh) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(m.faces.len() as u32).to_le_bytes());
    for f in &m.faces {
        b.extend_from_slice(&[0u8; 12]);
        for &i in f {
            let p = m.positions[i];
            for c in [p.x, p.y, p.z] {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

/// ASCII STL of a mesh.
pub fn stl_ascii(m: &TriMesh) -> Vec<u8> {
    let mut s = String::from("solid corpus\n");
    for f in &m.faces {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in f {
            let p = m.positions[i];
            s.push_str(&format!("   vertex {:?} {:?} {:?}\n", p.x, p.y, p.z));
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid corpus\n");
    s.into_bytes()
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        s.push(A[(n >> 18) as usize & 63] as char);
        s.push(A[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 { A[(n >> 6) as usize & 63] as char } else { '=' });
        s.push(if c.len() > 2 { A[n as usize & 63] as char } else { '=' });
    }
    s
}

/// glTF JSON (without the buffer URI) and binary buffer of a mesh: f32 positions, u32 indices.
/// `vertex_count` and `index_count` override the accessor counts (for absurd-header cases).
pub fn gltf_parts(m: &TriMesh, vertex_count: Option<u64>, index_count: Option<u64>) -> (String, Vec<u8>) {
    let mut bin = Vec::new();
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &m.positions {
        for (k, c) in [p.x, p.y, p.z].into_iter().enumerate() {
            let c = c as f32;
            bin.extend_from_slice(&c.to_le_bytes());
            if c.is_finite() {
                lo[k] = lo[k].min(c);
                hi[k] = hi[k].max(c);
            }
        }
    }
    let pos_len = bin.len();
    for f in &m.faces {
        for &i in f {
            bin.extend_from_slice(&(i as u32).to_le_bytes());
        }
    }
    let idx_len = bin.len() - pos_len;
    let nv = vertex_count.unwrap_or(m.positions.len() as u64);
    let ni = index_count.unwrap_or(3 * m.faces.len() as u64);
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"mode":4}}]}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":{nv},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},{{"bufferView":1,"componentType":5125,"count":{ni},"type":"SCALAR"}}],"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{idx_len}}}],"buffers":[{{"byteLength":{}BUFFER_URI}}]}}"#,
        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], bin.len()
    );
    (json, bin)
}

/// `.gltf` with the buffer embedded as a `data:` URI.
pub fn gltf_embedded(m: &TriMesh) -> Vec<u8> {
    let (json, bin) = gltf_parts(m, None, None);
    json.replace("BUFFER_URI", &format!(r#","uri":"data:application/octet-stream;base64,{}""#, base64(&bin))).into_bytes()
}

/// GLB container of a JSON text (BUFFER_URI removed) and a BIN chunk.
pub fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.replace("BUFFER_URI", "").into_bytes();
    while j.len() % 4 != 0 {
        j.push(b' ');
    }
    let mut bin = bin.to_vec();
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// GLB of a mesh.
pub fn glb_of(m: &TriMesh) -> Vec<u8> {
    let (json, bin) = gltf_parts(m, None, None);
    glb(&json, &bin)
}

/// ASCII PLY of a mesh (float vertices, uchar/int lists).
pub fn ply_ascii(m: &TriMesh) -> Vec<u8> {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment corpus\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        m.positions.len(),
        m.faces.len()
    );
    for p in &m.positions {
        s.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for f in &m.faces {
        s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    s.into_bytes()
}

/// One encoding of a mesh: a file extension, the format to force, and the bytes.
#[derive(Clone, Debug)]
pub struct Encoded {
    /// Short label, also the file extension's stem: "obj", "off", "ply", "ply-ascii", "stl", "stl-ascii", ...
    pub label: &'static str,
    /// The format.
    pub format: Format,
    /// The file bytes.
    pub bytes: Vec<u8>,
    /// True for formats that keep vertex indices (OBJ, OFF, PLY, glTF); STL has only corners (welded).
    pub indexed: bool,
}

impl Encoded {
    /// A file name for this encoding of `case`.
    pub fn file_name(&self, case: &str) -> String {
        format!("{case}.{}.{}", self.label, self.format.extension())
    }
}

/// Every encoding of `m`: OBJ, OFF, binary PLY (writer), ASCII PLY, binary and ASCII STL, glTF, GLB.
/// Meshes with out-of-range indices get only the indexed encodings (STL cannot express them).
pub fn encodings(m: &TriMesh) -> Vec<Encoded> {
    let n = m.positions.len();
    let in_range = m.faces.iter().flatten().all(|&i| i < n);
    let raw_obj = || {
        // write_mesh refuses out-of-range indices, so write the text by hand.
        let mut s = String::new();
        for p in &m.positions {
            s.push_str(&format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z));
        }
        for f in &m.faces {
            s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
        }
        s.into_bytes()
    };
    let raw_off = || {
        let mut s = format!("OFF\n{} {} 0\n", m.positions.len(), m.faces.len());
        for p in &m.positions {
            s.push_str(&format!("{:?} {:?} {:?}\n", p.x, p.y, p.z));
        }
        for f in &m.faces {
            s.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
        }
        s.into_bytes()
    };
    let e = |label, format, bytes, indexed| Encoded { label, format, bytes, indexed };
    let mut v = vec![
        e("obj", Format::Obj, if in_range { write_mesh(m, Format::Obj).unwrap() } else { raw_obj() }, true),
        e("off", Format::Off, if in_range { write_mesh(m, Format::Off).unwrap() } else { raw_off() }, true),
        e("ply-ascii", Format::Ply, ply_ascii(m), true),
        e("gltf", Format::Gltf, gltf_embedded(m), true),
        e("glb", Format::Glb, glb_of(m), true),
    ];
    if in_range {
        v.push(e("ply", Format::Ply, write_mesh(m, Format::Ply).unwrap(), true));
        v.push(e("stl", Format::Stl, stl_binary(m), false));
        v.push(e("stl-ascii", Format::Stl, stl_ascii(m), false));
    }
    v
}

// ---------------------------------------------------------------------------------------------------------
// Byte-level cases.

/// Seeded splitmix64.
pub struct Rng(pub u64);

impl Rng {
    /// Next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.unit().max(1e-300);
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// A file whose header claims far more elements than it holds. `label` names the format/field.
#[derive(Clone, Debug)]
pub struct HugeHeader {
    /// Name used in messages and file names.
    pub label: &'static str,
    /// The format.
    pub format: Format,
    /// The bytes (a tetrahedron's data, or less, after the lying header).
    pub bytes: Vec<u8>,
}

/// Headers claiming `count` elements (vertices, faces, triangles, accessor elements, list entries, chunk
/// bytes) over the data of a tetrahedron.
pub fn huge_headers(count: u64) -> Vec<HugeHeader> {
    let tet = tetrahedron();
    let c32 = count.min(u32::MAX as u64) as u32;
    let mut v = Vec::new();
    let mut push = |label, format, bytes| v.push(HugeHeader { label, format, bytes });

    let off = String::from_utf8(write_mesh(&tet, Format::Off).unwrap()).unwrap();
    push("off-vertices", Format::Off, off.replacen("4 4 0", &format!("{count} 4 0"), 1).into_bytes());
    push("off-faces", Format::Off, off.replacen("4 4 0", &format!("4 {count} 0"), 1).into_bytes());
    push("off-polygon", Format::Off, format!("OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n{count} 0 1 2\n").into_bytes());

    let ply = write_mesh(&tet, Format::Ply).unwrap();
    let text_end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8(ply[..text_end].to_vec()).unwrap();
    let body = &ply[text_end..];
    let with = |h: String| {
        let mut b = h.into_bytes();
        b.extend_from_slice(body);
        b
    };
    push("ply-vertices", Format::Ply, with(header.replacen("element vertex 4", &format!("element vertex {count}"), 1)));
    push("ply-faces", Format::Ply, with(header.replacen("element face 4", &format!("element face {count}"), 1)));
    // A list count far beyond the data: the first face claims `count` indices (int list counts).
    let h = header.replacen("property list uchar", "property list int", 1);
    let h = if h == header { header.replacen("property list uint8", "property list int", 1) } else { h };
    let mut b = h.clone().into_bytes();
    b.extend_from_slice(&body[..4 * 24]); // the four vertices (doubles)
    b.extend_from_slice(&c32.min(i32::MAX as u32).to_le_bytes());
    b.extend_from_slice(&[0u8; 12]);
    push("ply-list", Format::Ply, b);
    // An extra element with a huge count before the vertices.
    let h = header.replacen("element vertex", &format!("element junk {count}\nproperty double w\nelement vertex"), 1);
    push("ply-extra-element", Format::Ply, with(h));
    let ascii = String::from_utf8(ply_ascii(&tet)).unwrap();
    push("ply-ascii-vertices", Format::Ply, ascii.replacen("element vertex 4", &format!("element vertex {count}"), 1).into_bytes());

    let mut stl = stl_binary(&tet);
    stl[80..84].copy_from_slice(&c32.to_le_bytes());
    push("stl-triangles", Format::Stl, stl);

    let (json, bin) = gltf_parts(&tet, Some(count), None);
    push("glb-vertices", Format::Glb, glb(&json, &bin));
    let (json, bin) = gltf_parts(&tet, None, Some(count));
    push("glb-indices", Format::Glb, glb(&json, &bin));
    let (json, bin) = gltf_parts(&tet, None, None);
    push(
        "gltf-buffer-length",
        Format::Gltf,
        json.replacen(&format!(r#""byteLength":{}BUFFER_URI"#, bin.len()), &format!(r#""byteLength":{count},"uri":"data:application/octet-stream;base64,AAAA""#), 1)
            .into_bytes(),
    );
    let mut g = glb_of(&tet);
    g[12..16].copy_from_slice(&c32.to_le_bytes()); // JSON chunk length
    push("glb-chunk-length", Format::Glb, g);
    let mut g = glb_of(&tet);
    g[8..12].copy_from_slice(&c32.to_le_bytes()); // total length
    push("glb-total-length", Format::Glb, g);
    v
}

/// `count` bytes of seeded noise.
pub fn random_bytes(seed: u64, count: usize) -> Vec<u8> {
    let mut r = Rng(seed);
    (0..count).map(|_| r.next() as u8).collect()
}

/// Encodings of the tetrahedron with their magic spoiled: (label, format, bytes).
pub fn wrong_magic() -> Vec<(&'static str, Format, Vec<u8>)> {
    let tet = tetrahedron();
    let swap = |b: Vec<u8>, from: &[u8], to: &[u8]| {
        let i = b.windows(from.len()).position(|w| w == from).unwrap();
        let mut out = b[..i].to_vec();
        out.extend_from_slice(to);
        out.extend_from_slice(&b[i + from.len()..]);
        out
    };
    vec![
        ("off", Format::Off, swap(write_mesh(&tet, Format::Off).unwrap(), b"OFF", b"OFX")),
        ("ply", Format::Ply, swap(write_mesh(&tet, Format::Ply).unwrap(), b"ply", b"plz")),
        ("ply-format", Format::Ply, swap(write_mesh(&tet, Format::Ply).unwrap(), b"binary_little_endian", b"binary_middle_endian")),
        ("glb", Format::Glb, swap(glb_of(&tet), b"glTF", b"gLTF")),
        ("glb-version", Format::Glb, {
            let mut g = glb_of(&tet);
            g[4] = 7;
            g
        }),
        ("glb-chunk", Format::Glb, swap(glb_of(&tet), b"JSON", b"JSOX")),
        ("gltf", Format::Gltf, swap(gltf_embedded(&tet), b"{", b"[")),
        ("stl-ascii", Format::Stl, swap(stl_ascii(&tet), b"solid", b"solix")),
        ("obj", Format::Obj, swap(write_mesh(&tet, Format::Obj).unwrap(), b"v ", b"vv ")),
    ]
}
