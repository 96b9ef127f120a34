//! Tests of `cubecorr::mesh::io`: round trips, every reader on small hand-written inputs, the real data sets
//! (when present) and malformed input of every format (must give an error, never a panic).

use std::panic::catch_unwind;

use cubecorr::mesh::io::{read_mesh, read_vts, write_mesh, Format, LoadedMesh, ReadOptions};
use cubecorr::math::Vec3;
use cubecorr::{Error, TriMesh};

// ---------------------------------------------------------------------------------------------------------
// Helpers: shapes, a seeded PRNG, binary builders.

/// Icosahedron (12 vertices, 20 faces), CCW outward.
fn icosahedron() -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let p = [
        [-1.0, t, 0.0], [1.0, t, 0.0], [-1.0, -t, 0.0], [1.0, -t, 0.0],
        [0.0, -1.0, t], [0.0, 1.0, t], [0.0, -1.0, -t], [0.0, 1.0, -t],
        [t, 0.0, -1.0], [t, 0.0, 1.0], [-t, 0.0, -1.0], [-t, 0.0, 1.0],
    ];
    let f = [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
        [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
        [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ];
    TriMesh::new(p.iter().map(|a| Vec3::from_array(*a)).collect(), f.to_vec())
}

/// Unit cube [0,1]^3 (8 vertices, 12 faces), CCW outward.
fn cube() -> TriMesh {
    let p: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    // Quads (CCW from outside), split into two triangles each.
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let mut f = Vec::new();
    for q in quads {
        f.push([q[0], q[1], q[2]]);
        f.push([q[0], q[2], q[3]]);
    }
    TriMesh::new(p, f)
}

/// 6 x signed volume; positive for a closed CCW-outward mesh.
fn signed_volume6(m: &TriMesh) -> f64 {
    m.faces
        .iter()
        .map(|&[a, b, c]| m.positions[a].dot(m.positions[b].cross(m.positions[c])))
        .sum()
}

/// splitmix64.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A mesh with awkward coordinates (not representable in short decimal, tiny, huge, negative zero).
fn awkward_mesh() -> TriMesh {
    let mut m = icosahedron();
    let mut rng = Rng(7);
    for p in m.positions.iter_mut() {
        *p = *p * (1.0 / 3.0) + Vec3::new(rng.unit() * 1e-7, rng.unit(), -rng.unit() * 12345.678);
    }
    m.positions[0] = Vec3::new(-0.0, 1e-300, 5e-324);
    m.positions[1] = Vec3::new(f64::MAX, -f64::MIN_POSITIVE, 0.1);
    m
}

fn read(bytes: &[u8], format: Option<Format>) -> cubecorr::Result<LoadedMesh> {
    read_mesh(bytes, format, &ReadOptions::default())
}

fn assert_same_bits(a: &TriMesh, b: &TriMesh) {
    assert_eq!(a.faces, b.faces);
    assert_eq!(a.positions.len(), b.positions.len());
    for (i, (p, q)) in a.positions.iter().zip(&b.positions).enumerate() {
        for k in 0..3 {
            assert_eq!(p[k].to_bits(), q[k].to_bits(), "vertex {i} coordinate {k}: {} vs {}", p[k], q[k]);
        }
    }
}

/// Binary PLY writer for tests: vertex (float x, uchar red, double y, float z) and face
/// (uchar flags, list `count_ty` int vertex_indices), any endianness.
fn ply_binary(mesh: &TriMesh, big: bool, count_ty: &str) -> Vec<u8> {
    let enc = if big { "binary_big_endian" } else { "binary_little_endian" };
    let mut out = format!(
        "ply\r\nformat {enc} 1.0\r\ncomment test\r\nelement vertex {}\r\nproperty float x\r\nproperty uchar red\r\n\
         property double y\r\nproperty float z\r\nelement face {}\r\nproperty uchar flags\r\n\
         property list {count_ty} int vertex_indices\r\nelement edge 1\r\nproperty list uchar int vertex_pair\r\n\
         end_header\r\n",
        mesh.positions.len(),
        mesh.faces.len()
    )
    .into_bytes();
    let put = |out: &mut Vec<u8>, le: &[u8]| {
        let mut b = le.to_vec();
        if big {
            b.reverse();
        }
        out.extend_from_slice(&b);
    };
    for p in &mesh.positions {
        put(&mut out, &(p.x as f32).to_le_bytes());
        out.push(200);
        put(&mut out, &p.y.to_le_bytes());
        put(&mut out, &(p.z as f32).to_le_bytes());
    }
    for f in &mesh.faces {
        out.push(7);
        match count_ty {
            "uchar" => out.push(3),
            "int" => put(&mut out, &3i32.to_le_bytes()),
            "ushort" => put(&mut out, &3u16.to_le_bytes()),
            _ => unreachable!(),
        }
        for &i in f {
            put(&mut out, &(i as i32).to_le_bytes());
        }
    }
    out.push(2);
    put(&mut out, &0i32.to_le_bytes());
    put(&mut out, &1i32.to_le_bytes());
    out
}

/// Unwelded binary STL of a mesh (three corners per facet).
fn stl_binary(mesh: &TriMesh) -> Vec<u8> {
    let mut out = vec![b' '; 80];
    out[..11].copy_from_slice(b"test header");
    out.extend_from_slice(&(mesh.faces.len() as u32).to_le_bytes());
    for (f, n) in mesh.faces.iter().zip(mesh.face_normals()) {
        for c in [n.x, n.y, n.z] {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
        for &i in f {
            let p = mesh.positions[i];
            for c in [p.x, p.y, p.z] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}

fn stl_ascii(mesh: &TriMesh) -> Vec<u8> {
    let mut s = String::from("solid test cube\n");
    for (f, n) in mesh.faces.iter().zip(mesh.face_normals()) {
        s += &format!("  facet normal {} {} {}\n    outer loop\n", n.x, n.y, n.z);
        for &i in f {
            let p = mesh.positions[i];
            s += &format!("      vertex {:e} {:e} {:e}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s += "endsolid test cube\n";
    s.into_bytes()
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for chunk in data.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// glTF pieces for a mesh: (binary buffer, JSON without the "buffers" entry's uri / with a placeholder).
/// Positions f32 VEC3 then u16 indices; one node with the given JSON transform fragment.
fn gltf_parts(mesh: &TriMesh, node_transform: &str) -> (Vec<u8>, String) {
    let mut bin = Vec::new();
    for p in &mesh.positions {
        for c in [p.x, p.y, p.z] {
            bin.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    let pos_len = bin.len();
    for f in &mesh.faces {
        for &i in f {
            bin.extend_from_slice(&(i as u16).to_le_bytes());
        }
    }
    let idx_len = bin.len() - pos_len;
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":[1]{node_transform}}},{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{nv},"type":"VEC3"}},
{{"bufferView":1,"componentType":5123,"count":{ni},"type":"SCALAR"}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{idx_len}}}],
"buffers":[{{BUFFER}}]}}"#,
        nv = mesh.positions.len(),
        ni = mesh.faces.len() * 3,
    );
    (bin, json)
}

fn gltf_embedded(mesh: &TriMesh, node_transform: &str) -> Vec<u8> {
    let (bin, json) = gltf_parts(mesh, node_transform);
    let buffer = format!(
        r#""byteLength":{},"uri":"data:application/octet-stream;base64,{}""#,
        bin.len(),
        base64(&bin)
    );
    json.replace("{BUFFER}", &format!("{{{buffer}}}")).into_bytes()
}

fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while j.len() % 4 != 0 {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

fn glb_of(mesh: &TriMesh, node_transform: &str) -> Vec<u8> {
    let (bin, json) = gltf_parts(mesh, node_transform);
    let json = json.replace("{BUFFER}", &format!("{{\"byteLength\":{}}}", bin.len()));
    glb(&json, &bin)
}

// ---------------------------------------------------------------------------------------------------------
// Format detection and names.

#[test]
fn format_names_and_sniffing() {
    assert_eq!(Format::from_name("cat-01.OBJ"), Some(Format::Obj));
    assert_eq!(Format::from_name("off"), Some(Format::Off));
    assert_eq!(Format::from_name(".ply"), Some(Format::Ply));
    assert_eq!(Format::from_name("a.b.stl"), Some(Format::Stl));
    assert_eq!(Format::from_name("x.gltf"), Some(Format::Gltf));
    assert_eq!(Format::from_name("x.GLB"), Some(Format::Glb));
    assert_eq!(Format::from_name("x.txt"), None);
    assert_eq!(Format::from_name(""), None);
    for f in Format::ALL {
        assert_eq!(Format::from_name(f.extension()), Some(f));
        assert!(!f.name().is_empty());
    }
    let m = cube();
    assert_eq!(Format::sniff(&write_mesh(&m, Format::Obj).unwrap()), Some(Format::Obj));
    assert_eq!(Format::sniff(&write_mesh(&m, Format::Off).unwrap()), Some(Format::Off));
    assert_eq!(Format::sniff(&write_mesh(&m, Format::Ply).unwrap()), Some(Format::Ply));
    assert_eq!(Format::sniff(&stl_binary(&m)), Some(Format::Stl));
    assert_eq!(Format::sniff(&stl_ascii(&m)), Some(Format::Stl));
    assert_eq!(Format::sniff(&gltf_embedded(&m, "")), Some(Format::Gltf));
    assert_eq!(Format::sniff(&glb_of(&m, "")), Some(Format::Glb));
    assert_eq!(Format::sniff(b"# comment\n\nOFF\n"), Some(Format::Off));
    assert_eq!(Format::sniff(b"hello world"), None);
    assert_eq!(Format::sniff(b""), None);
    // read_mesh with None sniffs.
    let l = read(&write_mesh(&m, Format::Ply).unwrap(), None).unwrap();
    assert_eq!(l.format, Format::Ply);
    assert!(read(b"hello world", None).is_err());
}

// ---------------------------------------------------------------------------------------------------------
// Round trips.

#[test]
fn round_trip_exact_for_every_writable_format() {
    for mesh in [icosahedron(), cube(), awkward_mesh()] {
        for format in [Format::Obj, Format::Off, Format::Ply] {
            let bytes = write_mesh(&mesh, format).unwrap();
            let loaded = read(&bytes, Some(format)).unwrap();
            assert_eq!(loaded.format, format);
            assert!(loaded.repairs.is_empty(), "{format}: {:?}", loaded.repairs.describe());
            assert_same_bits(&mesh, &loaded.mesh);
            // Sniffed read gives the same.
            assert_same_bits(&mesh, &read(&bytes, None).unwrap().mesh);
        }
    }
}

#[test]
fn writer_refuses_unwritable_formats_and_bad_indices() {
    for f in [Format::Stl, Format::Gltf, Format::Glb] {
        assert!(matches!(write_mesh(&cube(), f), Err(Error::InvalidOption { .. })));
    }
    let mut m = cube();
    m.faces[3][1] = 8;
    assert!(write_mesh(&m, Format::Obj).is_err());
}

#[test]
fn non_finite_coordinates_are_read() {
    let mut m = icosahedron();
    m.positions[2] = Vec3::new(f64::NAN, f64::INFINITY, f64::NEG_INFINITY);
    for f in [Format::Obj, Format::Off, Format::Ply] {
        let l = read(&write_mesh(&m, f).unwrap(), Some(f)).unwrap();
        let p = l.mesh.positions[2];
        assert!(p.x.is_nan() && p.y == f64::INFINITY && p.z == f64::NEG_INFINITY, "{f}: {p:?}");
    }
    let obj = b"v nan inf -infinity\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    assert!(read(obj, Some(Format::Obj)).unwrap().mesh.positions[0].x.is_nan());
}

// ---------------------------------------------------------------------------------------------------------
// OBJ.

#[test]
fn obj_features() {
    let text = b"# a quad and a triangle\r\n\
        mtllib x.mtl\r\no thing\r\n\
        v 0 0 0\r\nv 1 0 0 1.0\r\nv 1 1 0 0.5 0.5 0.5\r\n\
        v 0 1 \\\r\n 0\r\n\
        vt 0 0\r\nvn 0 0 1\r\n\
        g group\r\nusemtl m\r\ns 1\r\n\
        f 1/1/1 2/1/1 3/1/1 4/1/1\r\n\
        v 0.5 0.5 1 # apex\r\n\
        f -1//1 -4//1 -5//1\r\n\
        f 5/1 3/1 4/1\r\n\
        l 1 2\r\n";
    let l = read(text, Some(Format::Obj)).unwrap();
    let m = &l.mesh;
    assert_eq!(m.positions.len(), 5);
    assert_eq!(m.positions[3], Vec3::new(0.0, 1.0, 0.0));
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [4, 1, 0], [4, 2, 3]]);
    assert_eq!(l.repairs.triangulated_polygons, 1);
    assert_eq!(l.repairs.describe().len(), 1);
    assert!(l.repairs.describe()[0].contains("triangulated"));
    // Forward references are accepted.
    let fwd = b"f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n";
    assert_eq!(read(fwd, Some(Format::Obj)).unwrap().mesh.faces, vec![[0, 1, 2]]);
}

#[test]
fn obj_errors() {
    let cases: &[&[u8]] = &[
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",     // out of range
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",     // zero index
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n",  // relative out of range
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",       // too few
        b"v 0 0\nf 1 1 1\n",                          // too few coords
        b"v 0 x 0\nf 1 1 1\n",                        // bad number
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 a 3\n",     // bad index
        b"v 0 0 0\n",                                 // no faces
        b"",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n",
        b"v 0 0 0\0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",   // NUL
    ];
    for (k, c) in cases.iter().enumerate() {
        let r = read(c, Some(Format::Obj));
        assert!(r.is_err(), "case {k} should fail");
    }
    match read(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", Some(Format::Obj)) {
        Err(Error::Parse { format: "OBJ", line: Some(5), message }) => assert!(message.contains('4'), "{message}"),
        other => panic!("unexpected {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------------------
// OFF.

#[test]
fn off_features() {
    let text = b"# comment first\nCOFF 5 3 0\n\n0 0 0 255 0 0 255\n1 0 0 255 0 0 255\n1 1 0 1 1 1 1\n\
                 0 1 0 1 1 1 1 # c\n0.5 0.5 1 1 1 1 1\n4 0 1 2 3 0.5 0.5 0.5\n3 4 1 0\n3 4 2 3\n";
    let l = read(text, None).unwrap();
    assert_eq!(l.format, Format::Off);
    assert_eq!(l.mesh.positions.len(), 5);
    assert_eq!(l.mesh.faces, vec![[0, 1, 2], [0, 2, 3], [4, 1, 0], [4, 2, 3]]);
    assert_eq!(l.repairs.triangulated_polygons, 1);
    let text2 = b"OFF\r\n3 1 0\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n3 0 1 2\r\n";
    assert_eq!(read(text2, Some(Format::Off)).unwrap().mesh.faces, vec![[0, 1, 2]]);
}

#[test]
fn off_errors() {
    let cases: &[&[u8]] = &[
        b"OFX\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n",
        b"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        b"OFF\n-3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        b"OFF\n4000000 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        b"OFF\n99999999999999999999 1 0\n",
        b"OFF\n3 99999999999 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n",
        b"OFF BINARY\n",
        b"4OFF\n3 1 0\n",
        b"OFF\n",
        b"",
    ];
    for (k, c) in cases.iter().enumerate() {
        assert!(read(c, Some(Format::Off)).is_err(), "case {k} should fail");
    }
    assert!(matches!(
        read(b"OFF\n99999999999 1 0\n", Some(Format::Off)),
        Err(Error::TooLarge { what: "vertices", .. })
    ));
}

// ---------------------------------------------------------------------------------------------------------
// PLY.

#[test]
fn ply_ascii_with_extra_properties() {
    let text = b"ply\nformat ascii 1.0\ncomment hi\nobj_info x\nelement vertex 5\nproperty float32 x\n\
        property float32 y\nproperty int confidence\nproperty float32 z\nelement material 1\nproperty uchar r\n\
        element face 3\nproperty list uchar uint vertex_index\nproperty list uchar float texcoord\nend_header\n\
        0 0 7 0\n1 0 7 0\n1 1 7 0\n0 1 7 0\n0.5 0.5 7 1e0\n255\n4 0 1 2 3 0\n3 4 1 0 2 0.5 0.5\n3 4 2 3 0\n";
    let l = read(text, None).unwrap();
    assert_eq!(l.format, Format::Ply);
    assert_eq!(l.mesh.positions[4], Vec3::new(0.5, 0.5, 1.0));
    assert_eq!(l.mesh.faces, vec![[0, 1, 2], [0, 2, 3], [4, 1, 0], [4, 2, 3]]);
    assert_eq!(l.repairs.triangulated_polygons, 1);
}

#[test]
fn ply_binary_both_endians_and_count_types() {
    let m = icosahedron();
    for big in [false, true] {
        for count_ty in ["uchar", "int", "ushort"] {
            let bytes = ply_binary(&m, big, count_ty);
            let l = read(&bytes, None).unwrap();
            assert_eq!(l.mesh.faces, m.faces, "big {big} count {count_ty}");
            for (p, q) in l.mesh.positions.iter().zip(&m.positions) {
                // x, z stored as float, y as double.
                assert_eq!(p.x, q.x as f32 as f64);
                assert_eq!(p.y, q.y);
                assert_eq!(p.z, q.z as f32 as f64);
            }
        }
    }
}

#[test]
fn ply_errors() {
    let good = ply_binary(&cube(), false, "uchar");
    let header_end = good.windows(10).position(|w| w == b"end_header").unwrap() + 12;
    let with_header = |h: &str| {
        let mut v = h.as_bytes().to_vec();
        v.extend_from_slice(&good[header_end..]);
        v
    };
    let text = String::from_utf8_lossy(&good[..header_end]).to_string();
    let cases: Vec<Vec<u8>> = vec![
        good.clone().split_off(1).to_vec(), // "ly..." wrong magic
        with_header(&text.replace("element vertex 8", "element vertex 4000000")),
        with_header(&text.replace("element face 12", "element face 9000000")),
        with_header(&text.replace("element vertex 8", "element vertex -8")),
        with_header(&text.replace("binary_little_endian", "binary_middle_endian")),
        with_header(&text.replace("property float x", "property quad x")),
        with_header(&text.replace("property float x", "property float w")),
        with_header(&text.replace("end_header", "end_headr")),
        with_header(&text.replace("vertex_indices", "vertex_indices\nelement blob 99999999999")
            .replace("element blob 99999999999", "element blob 99999999999\nproperty int q")),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"
            .to_vec(),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n"
            .to_vec(),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n200 0 1 2\n"
            .to_vec(),
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
          end_header\n0 0 0\n1 0 0\n0 1 0\n"
            .to_vec(),
    ];
    for (k, c) in cases.iter().enumerate() {
        assert!(read(c, Some(Format::Ply)).is_err(), "case {k} should fail");
    }
    // Out-of-range index in a binary file.
    let mut m = cube();
    m.faces[5][2] = 8;
    assert!(read(&ply_binary(&m, true, "int"), Some(Format::Ply)).is_err());
}

// ---------------------------------------------------------------------------------------------------------
// STL.

fn check_welded_stl(l: &LoadedMesh, original: &TriMesh, precision_f32: bool) {
    let m = &l.mesh;
    assert_eq!(m.positions.len(), original.positions.len());
    assert_eq!(m.faces.len(), original.faces.len());
    assert_eq!(l.repairs.welded_vertices, 3 * original.faces.len() - original.positions.len());
    let map = l.repairs.vertex_map.as_ref().expect("vertex map");
    assert_eq!(map.len(), 3 * original.faces.len());
    for (f, (face, oface)) in m.faces.iter().zip(&original.faces).enumerate() {
        for c in 0..3 {
            assert_eq!(face[c], map[3 * f + c]);
            let want = original.positions[oface[c]];
            let want = if precision_f32 { want.as_vec3().as_dvec3() } else { want };
            assert_eq!(m.positions[face[c]], want);
        }
    }
    // Welded vertices are shared: each cube vertex is used by several faces.
    let mut uses = vec![0; m.positions.len()];
    for f in &m.faces {
        for &i in f {
            uses[i] += 1;
        }
    }
    assert!(uses.iter().all(|&u| u >= 3));
    assert!(signed_volume6(m) > 0.0);
}

#[test]
fn stl_binary_and_ascii_welded() {
    let c = cube();
    let bin = read(&stl_binary(&c), None).unwrap();
    assert_eq!(bin.format, Format::Stl);
    check_welded_stl(&bin, &c, true);
    assert!(bin.repairs.describe().iter().any(|s| s.contains("welded")));
    let ascii = read(&stl_ascii(&c), None).unwrap();
    check_welded_stl(&ascii, &c, false);
    // A binary file whose header starts with "solid" is still binary (size matches).
    let mut b = stl_binary(&c);
    b[..6].copy_from_slice(b"solid ");
    check_welded_stl(&read(&b, Some(Format::Stl)).unwrap(), &c, true);
    // Without welding: three vertices per facet, identity map.
    let opts = ReadOptions { weld_stl: false, ..ReadOptions::default() };
    let raw = read_mesh(&stl_binary(&c), Some(Format::Stl), &opts).unwrap();
    assert_eq!(raw.mesh.positions.len(), 36);
    assert!(raw.repairs.vertex_map.is_none() && raw.repairs.is_empty());
    // -0.0 welds with 0.0.
    let mut z = cube();
    z.positions[0] = Vec3::new(-0.0, 0.0, -0.0);
    assert_eq!(read(&stl_ascii(&z), None).unwrap().mesh.positions.len(), 8);
}

#[test]
fn stl_errors() {
    let c = cube();
    let mut huge = stl_binary(&c);
    huge[80..84].copy_from_slice(&1_000_000u32.to_le_bytes());
    let mut more = stl_binary(&c);
    more[80..84].copy_from_slice(&13u32.to_le_bytes());
    let cases: Vec<Vec<u8>> = vec![
        huge,
        more,
        vec![0u8; 50],
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid\n".to_vec(),
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n".to_vec(),
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 q 0\nvertex 0 1 0\nendloop\nendfacet\n".to_vec(),
        b"solid x\nendsolid x\n".to_vec(),
        b"solid x\nbanana\n".to_vec(),
    ];
    for (k, b) in cases.iter().enumerate() {
        assert!(read(b, Some(Format::Stl)).is_err(), "case {k} should fail");
    }
}

#[test]
fn drop_degenerate_faces_option() {
    let mut c = cube();
    c.faces.push([0, 1, 1]); // repeated vertex
    c.faces.push([0, 1, 0]);
    let bytes = stl_ascii(&c);
    let opts = ReadOptions { drop_degenerate_faces: true, ..ReadOptions::default() };
    let l = read_mesh(&bytes, None, &opts).unwrap();
    assert_eq!(l.mesh.faces.len(), 12);
    assert_eq!(l.repairs.dropped_faces, vec![12, 13]);
    assert!(l.repairs.describe().iter().any(|s| s.contains("dropped 2")));
    let kept = read(&bytes, None).unwrap();
    assert_eq!(kept.mesh.faces.len(), 14);
}

// ---------------------------------------------------------------------------------------------------------
// glTF / GLB.

#[test]
fn gltf_embedded_buffer_with_transform() {
    let ico = icosahedron();
    // translation (10, 0, 0) and scale 2: x -> 2x + (10, 0, 0).
    let bytes = gltf_embedded(&ico, r#","translation":[10,0,0],"scale":[2,2,2]"#);
    let l = read(&bytes, None).unwrap();
    assert_eq!(l.format, Format::Gltf);
    assert_eq!(l.mesh.faces, ico.faces);
    assert!(l.repairs.is_empty());
    for (p, q) in l.mesh.positions.iter().zip(&ico.positions) {
        let want = q.as_vec3().as_dvec3() * 2.0 + Vec3::new(10.0, 0.0, 0.0);
        assert!((*p - want).length() < 1e-12, "{p} vs {want}");
    }
    // External buffers are refused with a clear message.
    let ext = String::from_utf8(bytes).unwrap();
    let start = ext.find("data:").unwrap();
    let end = ext[start..].find('"').unwrap() + start;
    let ext = format!("{}mesh.bin{}", &ext[..start], &ext[end..]);
    match read(ext.as_bytes(), Some(Format::Gltf)) {
        Err(Error::Parse { message, .. }) => assert!(message.contains("external"), "{message}"),
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn glb_with_mirroring_matrix_keeps_faces_outward() {
    let ico = icosahedron();
    // Column-major matrix: mirror x, translate y by 3.
    let m = r#","matrix":[-1,0,0,0, 0,1,0,0, 0,0,1,0, 0,3,0,1]"#;
    let l = read(&glb_of(&ico, m), None).unwrap();
    assert_eq!(l.format, Format::Glb);
    assert_eq!(l.mesh.positions.len(), 12);
    for (p, q) in l.mesh.positions.iter().zip(&ico.positions) {
        let q = q.as_vec3().as_dvec3();
        assert!((*p - Vec3::new(-q.x, q.y + 3.0, q.z)).length() < 1e-12);
    }
    // Winding reversed by the reader: still outward (positive volume about the centre).
    let centre = Vec3::new(0.0, 3.0, 0.0);
    let shifted = l.mesh.transformed(|p| p - centre);
    assert!(signed_volume6(&shifted) > 0.0);
    // Same mesh with Format::Gltf given explicitly: the container is detected.
    assert_eq!(read(&glb_of(&ico, ""), Some(Format::Gltf)).unwrap().format, Format::Glb);
}

#[test]
fn gltf_non_indexed_strip_fan_and_welding() {
    // A non-indexed TRIANGLES square (6 vertices, 2 duplicated) plus a strip and a fan over 4 vertices.
    let quad = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
    let strip = [[0.0f32, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 5.0], [1.0, 1.0, 5.0]];
    let fan = [[0.0f32, 0.0, 9.0], [1.0, 0.0, 9.0], [1.0, 1.0, 9.0], [0.0, 1.0, 9.0]];
    let mut bin = Vec::new();
    for p in quad.iter().chain(&strip).chain(&fan) {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"meshes":[{{"primitives":[
{{"attributes":{{"POSITION":0}}}},{{"attributes":{{"POSITION":1}},"mode":5}},{{"attributes":{{"POSITION":2}},"mode":6}},
{{"attributes":{{"POSITION":2}},"mode":1}}]}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":6,"type":"VEC3"}},
{{"bufferView":0,"byteOffset":72,"componentType":5126,"count":4,"type":"VEC3"}},
{{"bufferView":0,"byteOffset":120,"componentType":5126,"count":4,"type":"VEC3"}}],
"bufferViews":[{{"buffer":0,"byteLength":{n}}}],
"buffers":[{{"byteLength":{n},"uri":"data:application/gltf-buffer;base64,{b64}"}}]}}"#,
        n = bin.len(),
        b64 = base64(&bin)
    );
    let l = read(json.as_bytes(), None).unwrap();
    // No scene and no nodes: the mesh is read untransformed. 2 + 2 + 2 triangles; the line primitive is skipped.
    assert_eq!(l.mesh.faces.len(), 6);
    assert_eq!(l.mesh.positions.len(), 12);
    assert_eq!(l.repairs.welded_vertices, 2);
    let map = l.repairs.vertex_map.as_ref().unwrap();
    assert_eq!(map.len(), 14);
    assert_eq!(map[3], 0);
    assert_eq!(map[4], 2);
    // Every triangle faces +z (all inputs are CCW seen from +z).
    for f in 0..6 {
        let [a, b, c] = l.mesh.corners(f);
        assert!((b - a).cross(c - a).z > 0.0, "face {f}");
    }
}

#[test]
fn gltf_errors() {
    // `str::replace` that insists on a match, so that every case really is malformed.
    trait Rep {
        fn rep(&self, a: &str, b: &str) -> String;
    }
    impl Rep for String {
        fn rep(&self, a: &str, b: &str) -> String {
            assert!(self.contains(a), "{a} not found");
            self.replace(a, b)
        }
    }
    let ico = icosahedron();
    let good_glb = glb_of(&ico, "");
    let good_json = String::from_utf8(gltf_embedded(&ico, "")).unwrap();
    let mut cases: Vec<Vec<u8>> = Vec::new();
    // Wrong magic / version / length.
    let mut v = good_glb.clone();
    v[4] = 3;
    cases.push(v);
    let mut v = good_glb.clone();
    v[8..12].copy_from_slice(&5u32.to_le_bytes());
    cases.push(v);
    let mut v = good_glb.clone();
    v[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
    cases.push(v);
    // Accessor count beyond the data.
    cases.push(good_json.rep(r#""count":12,"#, r#""count":1000000,"#).into_bytes());
    // Index out of range: point index accessor at the position data, reading floats as u16.
    cases.push(good_json.rep(r#""count":60,"type":"SCALAR""#, r#""count":60,"type":"SCALAR","byteOffset":0"#)
        .rep(r#"{"bufferView":1,"componentType":5123"#, r#"{"bufferView":0,"componentType":5123"#)
        .into_bytes());
    // Byte length larger than the data.
    let n = 12 * 12 + 60 * 2;
    let ok_len = format!(r#""byteLength":{n},"uri""#);
    assert!(good_json.contains(&ok_len));
    cases.push(good_json.rep(&ok_len, r#""byteLength":99999,"uri""#).into_bytes());
    cases.push(good_json.rep("base64,", "base64,@@").into_bytes());
    cases.push(b"{}".to_vec());
    cases.push(b"{\"asset\":{\"version\":\"2.0\"}}".to_vec());
    cases.push(b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[".to_vec());
    // A node that is its own child.
    cases.push(good_json.rep(r#"{"mesh":0}"#, r#"{"mesh":0,"children":[1]}"#).into_bytes());
    for (k, b) in cases.iter().enumerate() {
        let r = catch_unwind(|| read(b, Some(Format::Gltf)));
        assert!(matches!(r, Ok(Err(_))), "case {k}: {r:?}");
    }
}

// ---------------------------------------------------------------------------------------------------------
// VTS.

#[test]
fn vts_reading() {
    assert_eq!(read_vts(b"1\n5\r\n\n3\n").unwrap(), vec![0, 4, 2]);
    assert!(read_vts(b"1\n0\n").is_err());
    assert!(read_vts(b"1\n-2\n").is_err());
    assert!(read_vts(b"1\nx\n").is_err());
    assert!(read_vts(b"").is_err());
}

// ---------------------------------------------------------------------------------------------------------
// Real data (skipped when absent).

fn data_dir(sub: &str) -> Option<std::path::PathBuf> {
    let p = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(sub);
    if p.is_dir() {
        Some(p)
    } else {
        println!("skipping: {} not found", p.display());
        None
    }
}

fn files_with_ext(dir: &std::path::Path, ext: &str) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
fn real_sumner_meshes() {
    use cubecorr::mesh::io::read_mesh_file;
    let Some(dir) = data_dir("sumner") else { return };
    let files = files_with_ext(&dir, "obj");
    assert!(!files.is_empty());
    let mut cat_faces = None;
    for path in files {
        let l = read_mesh_file(&path, &ReadOptions::default()).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        assert_eq!(l.format, Format::Obj);
        assert!(l.repairs.is_empty(), "{name}: {:?}", l.repairs.describe());
        if name.starts_with("cat") {
            assert_eq!(l.mesh.positions.len(), 7207, "{name}");
            assert_eq!(l.mesh.faces.len(), 14410, "{name}");
            // Identical connectivity across poses.
            match &cat_faces {
                None => cat_faces = Some(l.mesh.faces.clone()),
                Some(f) => assert_eq!(f, &l.mesh.faces, "{name}"),
            }
        } else if name.starts_with("lion") {
            assert_eq!(l.mesh.positions.len(), 5000, "{name}");
            // Closed genus-zero: F = 2V - 4.
            assert_eq!(l.mesh.faces.len(), 2 * 5000 - 4, "{name}");
        }
        assert!(l.mesh.positions.iter().all(|p| p.is_finite()));
    }
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
fn real_tosca_meshes_and_correspondences() {
    use cubecorr::mesh::io::read_mesh_file;
    let Some(dir) = data_dir("tosca5k") else { return };
    let files = files_with_ext(&dir, "off");
    assert!(!files.is_empty());
    for path in &files {
        let l = read_mesh_file(path, &ReadOptions::default()).unwrap();
        // Expected counts from the header.
        let text = std::fs::read_to_string(path).unwrap();
        let counts: Vec<usize> = text
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .nth(1)
            .unwrap()
            .split_whitespace()
            .take(2)
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(l.mesh.positions.len(), counts[0], "{}", path.display());
        assert_eq!(l.mesh.faces.len(), counts[1], "{}", path.display());
        assert!((4000..=6000).contains(&counts[0]), "{}: about 5000 vertices", path.display());
        let stem = path.file_stem().unwrap().to_string_lossy();
        let vts = dir.join("corres").join(format!("{stem}.vts"));
        if let Ok(bytes) = std::fs::read(&vts) {
            let idx = read_vts(&bytes).unwrap();
            assert!(idx.iter().all(|&i| i < l.mesh.positions.len()), "{}", vts.display());
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Malformed input of every format: errors, never panics.

/// Valid samples of every format, with the format to force.
fn samples() -> Vec<(Format, Vec<u8>)> {
    let ico = icosahedron();
    let mut ascii_ply = Vec::from(&b"ply\nformat ascii 1.0\nelement vertex 12\nproperty double x\nproperty double y\nproperty double z\nelement face 20\nproperty list uchar int vertex_indices\nend_header\n"[..]);
    for p in &ico.positions {
        ascii_ply.extend_from_slice(format!("{} {} {}\n", p.x, p.y, p.z).as_bytes());
    }
    for f in &ico.faces {
        ascii_ply.extend_from_slice(format!("3 {} {} {}\n", f[0], f[1], f[2]).as_bytes());
    }
    vec![
        (Format::Obj, write_mesh(&ico, Format::Obj).unwrap()),
        (Format::Off, write_mesh(&ico, Format::Off).unwrap()),
        (Format::Ply, write_mesh(&ico, Format::Ply).unwrap()),
        (Format::Ply, ply_binary(&ico, true, "uchar")),
        (Format::Ply, ascii_ply),
        (Format::Stl, stl_binary(&ico)),
        (Format::Stl, stl_ascii(&ico)),
        (Format::Gltf, gltf_embedded(&ico, r#","rotation":[0,0,0.7071068,0.7071068]"#)),
        (Format::Glb, glb_of(&ico, r#","scale":[1,2,3]"#)),
    ]
}

fn binary(format: Format, bytes: &[u8]) -> bool {
    matches!(format, Format::Glb | Format::Gltf) || (format == Format::Ply && !bytes.starts_with(b"ply\nformat ascii"))
        || (format == Format::Stl && !bytes.starts_with(b"solid"))
}

#[test]
fn truncated_inputs_fail_cleanly() {
    for (format, bytes) in samples() {
        let full = read(&bytes, Some(format)).unwrap();
        let step = (bytes.len() / 300).max(1);
        let mut cut = 0;
        while cut < bytes.len() {
            let prefix = &bytes[..cut];
            for fmt in [Some(format), None] {
                let r = catch_unwind(|| read(prefix, fmt));
                let r = r.unwrap_or_else(|_| panic!("{format} truncated at {cut} panicked"));
                match r {
                    Err(_) => {}
                    Ok(l) => {
                        // A text file cut at a line end can still be valid: then it is a prefix of the mesh.
                        assert!(!binary(format, &bytes), "{format} truncated at {cut} was accepted");
                        assert!(l.mesh.positions.len() <= full.mesh.positions.len());
                        assert!(l.mesh.faces.len() <= full.mesh.faces.len());
                    }
                }
            }
            cut += step;
        }
    }
}

#[test]
fn random_bytes_fail_cleanly() {
    let mut rng = Rng(0x5EED);
    for round in 0..400 {
        let len = rng.below(3000);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        // Some rounds get a plausible magic so the reader goes deeper.
        let magic: &[u8] = match round % 8 {
            0 => b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n",
            1 => b"OFF\n3 1 0\n",
            2 => b"glTF\x02\x00\x00\x00",
            3 => b"solid ",
            4 => b"v 0 0 0\nf ",
            5 => b"{\"asset\":",
            _ => b"",
        };
        bytes.splice(0..0, magic.iter().copied());
        for fmt in [None, Some(Format::Obj), Some(Format::Off), Some(Format::Ply), Some(Format::Stl), Some(Format::Gltf), Some(Format::Glb)] {
            let r = catch_unwind(|| read(&bytes, fmt));
            match r {
                Err(_) => panic!("round {round} format {fmt:?} panicked"),
                Ok(r) => assert!(r.is_err(), "round {round} format {fmt:?} accepted random bytes"),
            }
        }
        assert!(catch_unwind(|| read_vts(&bytes)).is_ok());
    }
}

#[test]
fn mutated_inputs_never_panic() {
    // CUBECORR_IO_FUZZ_ROUNDS=100000 (with --release) fuzzes longer; the default keeps the test quick.
    let rounds: usize = std::env::var("CUBECORR_IO_FUZZ_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(300);
    let seed: u64 = std::env::var("CUBECORR_IO_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(42);
    let mut rng = Rng(seed);
    for (format, bytes) in samples() {
        for _ in 0..rounds {
            let mut b = bytes.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                match rng.below(3) {
                    0 => b[i] = rng.next() as u8,
                    1 => b[i] = b"0123456789-.e \n/#"[rng.below(17)],
                    _ => {
                        b.remove(i);
                    }
                }
            }
            let r = catch_unwind(|| read(&b, Some(format)));
            assert!(r.is_ok(), "{format} mutation panicked");
            if let Ok(Ok(l)) = r {
                // Whatever was accepted refers only to existing vertices.
                let n = l.mesh.positions.len();
                assert!(l.mesh.faces.iter().flatten().all(|&i| i < n));
            }
        }
    }
}

#[test]
fn limits_are_enforced() {
    let opts = ReadOptions { max_vertices: 10, max_faces: 100, ..ReadOptions::default() };
    for (format, bytes) in samples() {
        assert!(
            matches!(read_mesh(&bytes, Some(format), &opts), Err(Error::TooLarge { .. })),
            "{format} vertices"
        );
    }
    let opts = ReadOptions { max_vertices: 100, max_faces: 19, ..ReadOptions::default() };
    for (format, bytes) in samples() {
        assert!(matches!(read_mesh(&bytes, Some(format), &opts), Err(Error::TooLarge { .. })), "{format} faces");
    }
    let zero = ReadOptions { max_vertices: 0, ..ReadOptions::default() };
    assert!(matches!(read_mesh(b"", None, &zero), Err(Error::InvalidOption { .. })));
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
fn read_mesh_file_uses_extension_then_content() {
    use cubecorr::mesh::io::read_mesh_file;
    let dir = std::env::temp_dir().join(format!("cubecorr-io-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let m = icosahedron();
    let ply = dir.join("shape.ply");
    std::fs::write(&ply, write_mesh(&m, Format::Ply).unwrap()).unwrap();
    let unknown = dir.join("shape.bin");
    std::fs::write(&unknown, write_mesh(&m, Format::Off).unwrap()).unwrap();
    let opts = ReadOptions::default();
    assert_eq!(read_mesh_file(&ply, &opts).unwrap().format, Format::Ply);
    let l = read_mesh_file(&unknown, &opts).unwrap();
    assert_eq!(l.format, Format::Off);
    assert_same_bits(&m, &l.mesh);
    assert!(matches!(read_mesh_file(&dir.join("missing.obj"), &opts), Err(Error::Io(_))));
    std::fs::remove_dir_all(&dir).unwrap();
}
