//! glTF 2.0: `.gltf` JSON with buffers embedded as base64 `data:` URIs, and the binary `.glb` container.
//!
//! The JSON is parsed and validated by the `gltf` crate; the GLB container, buffers and accessors are read
//! here with explicit bounds checks. Every triangle primitive (`TRIANGLES`, `TRIANGLE_STRIP`,
//! `TRIANGLE_FAN`; indexed or not) of every mesh instance reachable from the default scene (else the first
//! scene, else every root node, else every mesh untransformed) is appended with its node's world transform
//! applied; a transform with negative determinant reverses the winding so faces stay outward. Points and
//! lines are skipped. File vertices are the primitive instances' vertices concatenated in traversal order
//! (depth-first, children in order); they are welded afterwards when [`ReadOptions::weld_stl`] is set.

use std::borrow::Cow;

use ::gltf::accessor::{DataType, Dimensions};
use ::gltf::buffer::Source;
use ::gltf::mesh::Mode;
use ::gltf::{Accessor, Document, Node, Semantic};
use glam::DMat4;

use super::text::{check_limit, perr};
use super::{Format, Raw, ReadOptions};
use crate::error::{Error, Result};
use crate::math::Vec3;

fn u32_at(b: &[u8], o: usize) -> Option<u32> {
    let s = b.get(o..o.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk.
fn parse_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>)> {
    const NAME: &str = "GLB";
    if bytes.len() < 12 || !bytes.starts_with(b"glTF") {
        return Err(perr(NAME, None, "missing the 12-byte 'glTF' header"));
    }
    let version = u32_at(bytes, 4).unwrap_or(0);
    if version != 2 {
        return Err(perr(NAME, None, format!("unsupported container version {version} (expected 2)")));
    }
    let length = u32_at(bytes, 8).unwrap_or(0) as usize;
    if length < 12 || length > bytes.len() {
        return Err(perr(
            NAME,
            None,
            format!("header length {length} does not match the file ({} bytes)", bytes.len()),
        ));
    }
    let data = &bytes[..length];
    let mut pos = 12usize;
    let mut json = None;
    let mut bin = None;
    while pos < data.len() {
        let (Some(clen), Some(ctype)) = (u32_at(data, pos), u32_at(data, pos + 4)) else {
            return Err(perr(NAME, None, format!("truncated chunk header at byte {pos}")));
        };
        let start = pos + 8;
        let end = start
            .checked_add(clen as usize)
            .filter(|&e| e <= data.len())
            .ok_or_else(|| perr(NAME, None, format!("chunk at byte {pos} ({clen} bytes) runs past the end")))?;
        let chunk = &data[start..end];
        match &ctype.to_le_bytes() {
            b"JSON" => {
                if json.is_some() {
                    return Err(perr(NAME, None, "more than one JSON chunk"));
                }
                json = Some(chunk);
            }
            b"BIN\0" => {
                if json.is_none() {
                    return Err(perr(NAME, None, "BIN chunk before the JSON chunk"));
                }
                if bin.is_none() {
                    bin = Some(chunk);
                }
            }
            _ => {
                if json.is_none() {
                    return Err(perr(NAME, None, "the first chunk is not JSON"));
                }
            }
        }
        pos = end;
    }
    let json = json.ok_or_else(|| perr(NAME, None, "no JSON chunk"))?;
    Ok((json, bin))
}

/// Standard or URL-safe base64, padding optional, whitespace ignored.
fn base64_decode(s: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let mut acc: u32 = 0;
    let mut bits = 0u32;
    let mut padded = false;
    for &c in s {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => {
                padded = true;
                continue;
            }
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        if padded {
            return None;
        }
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

fn data_uri(uri: &str) -> std::result::Result<Vec<u8>, String> {
    let Some(rest) = uri.strip_prefix("data:") else {
        let shown: String = uri.chars().take(60).collect();
        return Err(format!(
            "external buffer URI '{shown}' cannot be loaded from bytes: embed buffers as data: URIs or use GLB"
        ));
    };
    let Some((meta, payload)) = rest.split_once(',') else {
        return Err("malformed data: URI (no ',')".into());
    };
    if !meta.ends_with(";base64") {
        return Err("data: URI buffers must be base64-encoded".into());
    }
    base64_decode(payload.as_bytes()).ok_or_else(|| "invalid base64 in a data: URI".to_string())
}

struct Reader<'a> {
    name: &'static str,
    buffers: Vec<Cow<'a, [u8]>>,
}

impl Reader<'_> {
    fn err(&self, message: impl Into<String>) -> Error {
        perr(self.name, None, message)
    }

    /// The bytes `[offset, offset + needed)` of a buffer view, bounds-checked against the view and buffer.
    fn view_bytes(&self, view: &::gltf::buffer::View, what: &str) -> Result<&[u8]> {
        let buf = self
            .buffers
            .get(view.buffer().index())
            .ok_or_else(|| self.err(format!("{what}: missing buffer")))?;
        let end = view
            .offset()
            .checked_add(view.length())
            .filter(|&e| e <= buf.len())
            .ok_or_else(|| self.err(format!("{what}: buffer view {} runs past its buffer", view.index())))?;
        Ok(&buf[view.offset()..end])
    }

    /// Reads an accessor as `count * components` values (`f64`, exact for every glTF component type;
    /// normalised integers mapped to [0, 1] or [-1, 1]). Sparse accessors are supported.
    fn read_accessor(&self, acc: &Accessor, max_count: usize, what: &'static str) -> Result<(Vec<f64>, usize)> {
        let count = acc.count();
        check_limit(what, count as u64, max_count)?;
        let comps = acc.dimensions().multiplicity();
        let ty = acc.data_type();
        let elem = comps * ty.size();
        let normalized = acc.normalized();
        let label = format!("accessor {}", acc.index());
        let decode = |b: &[u8]| -> f64 {
            let raw = match ty {
                DataType::I8 => b[0] as i8 as f64,
                DataType::U8 => b[0] as f64,
                DataType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            };
            if !normalized {
                return raw;
            }
            match ty {
                DataType::I8 => (raw / 127.0).max(-1.0),
                DataType::U8 => raw / 255.0,
                DataType::I16 => (raw / 32767.0).max(-1.0),
                DataType::U16 => raw / 65535.0,
                DataType::U32 => raw / u32::MAX as f64,
                DataType::F32 => raw,
            }
        };
        let read_packed = |bytes: &[u8], offset: usize, stride: usize, n: usize, out: &mut Vec<f64>| -> Result<()> {
            if n == 0 {
                return Ok(());
            }
            let last = (n - 1)
                .checked_mul(stride)
                .and_then(|x| x.checked_add(offset))
                .and_then(|x| x.checked_add(elem))
                .filter(|&e| e <= bytes.len());
            if last.is_none() {
                return Err(self.err(format!("{label}: {n} elements run past the end of the buffer view")));
            }
            for k in 0..n {
                let base = offset + k * stride;
                for c in 0..comps {
                    let o = base + c * ty.size();
                    out.push(decode(&bytes[o..o + ty.size()]));
                }
            }
            Ok(())
        };
        let mut values: Vec<f64>;
        if let Some(view) = acc.view() {
            let bytes = self.view_bytes(&view, &label)?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(self.err(format!("{label}: byte stride {stride} is smaller than the element ({elem})")));
            }
            values = Vec::with_capacity(count.min(bytes.len() / elem.max(1) + 1) * comps);
            read_packed(bytes, acc.offset(), stride, count, &mut values)?;
        } else {
            values = vec![0.0; count * comps];
        }
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            let idx = sparse.indices();
            let isize = idx.index_type().size();
            let ibytes = self.view_bytes(&idx.view(), &label)?;
            let vals = sparse.values();
            let vbytes = self.view_bytes(&vals.view(), &label)?;
            let iend = n.checked_mul(isize).and_then(|x| x.checked_add(idx.offset()));
            let vend = n.checked_mul(elem).and_then(|x| x.checked_add(vals.offset()));
            if iend.is_none_or(|e| e > ibytes.len()) || vend.is_none_or(|e| e > vbytes.len()) {
                return Err(self.err(format!("{label}: sparse data runs past its buffer view")));
            }
            let mut sv = Vec::new();
            read_packed(vbytes, vals.offset(), elem, n, &mut sv)?;
            for k in 0..n {
                let o = idx.offset() + k * isize;
                let b = &ibytes[o..o + isize];
                let i = match isize {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                if i >= count {
                    return Err(self.err(format!("{label}: sparse index {i} >= count {count}")));
                }
                values[i * comps..(i + 1) * comps].copy_from_slice(&sv[k * comps..(k + 1) * comps]);
            }
        }
        Ok((values, comps))
    }
}

struct Builder<'r, 'a> {
    reader: &'r Reader<'a>,
    positions: Vec<Vec3>,
    faces: Vec<[usize; 3]>,
    max_raw_vertices: usize,
    max_faces: usize,
}

impl Builder<'_, '_> {
    fn emit_mesh(&mut self, mesh: ::gltf::Mesh, m: DMat4) -> Result<()> {
        let flip = glam::DMat3::from_mat4(m).determinant() < 0.0;
        for prim in mesh.primitives() {
            let mode = prim.mode();
            if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
                continue;
            }
            let label = format!("mesh {} primitive {}", mesh.index(), prim.index());
            let acc = prim
                .get(&Semantic::Positions)
                .ok_or_else(|| self.reader.err(format!("{label} has no POSITION attribute")))?;
            if acc.dimensions() != Dimensions::Vec3 {
                return Err(self.reader.err(format!("{label}: POSITION is not VEC3")));
            }
            // Check the face budget before reading anything (an accessor may be shared by many primitives).
            let corners = prim.indices().map_or(acc.count(), |ia| ia.count());
            let tri_count = match mode {
                Mode::Triangles => corners / 3,
                _ => corners.saturating_sub(2),
            };
            check_limit("faces", (self.faces.len() + tri_count) as u64, self.max_faces)?;
            let left = self.max_raw_vertices.saturating_sub(self.positions.len());
            let (p, _) = self.reader.read_accessor(&acc, left, "vertices")?;
            let nv = p.len() / 3;
            let base = self.positions.len();
            self.positions.extend(p.chunks_exact(3).map(|c| m.transform_point3(Vec3::new(c[0], c[1], c[2]))));
            let idx: Vec<usize> = match prim.indices() {
                Some(ia) => {
                    if ia.dimensions() != Dimensions::Scalar {
                        return Err(self.reader.err(format!("{label}: indices are not SCALAR")));
                    }
                    let (v, _) = self.reader.read_accessor(&ia, self.max_faces.saturating_mul(3), "face corners")?;
                    let mut out = Vec::with_capacity(v.len());
                    for x in v {
                        let i = x as usize;
                        if i >= nv {
                            return Err(self.reader.err(format!(
                                "{label} refers to vertex {i}, but the primitive has only {nv} vertices"
                            )));
                        }
                        out.push(base + i);
                    }
                    out
                }
                None => (base..base + nv).collect(),
            };
            for t in 0..tri_count {
                let [a, b, c] = match mode {
                    Mode::Triangles => [idx[3 * t], idx[3 * t + 1], idx[3 * t + 2]],
                    Mode::TriangleStrip => {
                        if t % 2 == 0 {
                            [idx[t], idx[t + 1], idx[t + 2]]
                        } else {
                            [idx[t], idx[t + 2], idx[t + 1]]
                        }
                    }
                    _ => [idx[0], idx[t + 1], idx[t + 2]],
                };
                self.faces.push(if flip { [a, c, b] } else { [a, b, c] });
            }
        }
        Ok(())
    }

    fn walk(&mut self, doc: &Document, roots: Vec<Node>) -> Result<()> {
        let mut visited = vec![false; doc.nodes().len()];
        let mut stack: Vec<(Node, DMat4)> = roots.into_iter().rev().map(|n| (n, DMat4::IDENTITY)).collect();
        while let Some((node, parent)) = stack.pop() {
            if std::mem::replace(&mut visited[node.index()], true) {
                return Err(self.reader.err(format!(
                    "node {} is reached twice (the node hierarchy must be a tree)",
                    node.index()
                )));
            }
            let local = node.transform().matrix().map(|col| col.map(f64::from));
            let m = parent * DMat4::from_cols_array_2d(&local);
            if let Some(mesh) = node.mesh() {
                self.emit_mesh(mesh, m)?;
            }
            let children: Vec<Node> = node.children().collect();
            for child in children.into_iter().rev() {
                stack.push((child, m));
            }
        }
        Ok(())
    }
}

/// Parses and validates the JSON. Missing or malformed `min` / `max` of POSITION accessors (required by
/// the specification, omitted by some exporters, unused here) are tolerated; every other validation error
/// is reported. The document's accessor methods rely on this validation (they index without checks).
fn parse_document(json: &[u8]) -> std::result::Result<Document, String> {
    use ::gltf::json::validation::Validate;
    let root: ::gltf::json::Root =
        ::gltf::json::deserialize::from_slice(json).map_err(|e| format!("invalid glTF JSON: {e}"))?;
    // The validation hook of gltf-json indexes `accessors` by the POSITION index without a bounds check:
    // check it first so that validation cannot panic.
    let position = ::gltf::json::validation::Checked::Valid(::gltf::json::mesh::Semantic::Positions);
    for (mi, mesh) in root.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            if let Some(acc) = prim.attributes.get(&position) {
                if acc.value() >= root.accessors.len() {
                    return Err(format!(
                        "mesh {mi} primitive {pi}: POSITION accessor {} does not exist",
                        acc.value()
                    ));
                }
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(&root, ::gltf::json::Path::new, &mut |path, error| {
        let p = path().to_string();
        if !(p.ends_with(".min") || p.ends_with(".max")) {
            errors.push(format!("{p}: {error}"));
        }
    });
    if !errors.is_empty() {
        let n = errors.len();
        errors.truncate(3);
        return Err(format!("invalid glTF ({n} validation error{}): {}", if n == 1 { "" } else { "s" }, errors.join("; ")));
    }
    Ok(Document::from_json_without_validation(root))
}

pub(crate) fn read(bytes: &[u8], opts: &ReadOptions) -> Result<(Raw, Format)> {
    let (format, json, blob) = if bytes.starts_with(b"glTF") {
        let (j, b) = parse_glb(bytes)?;
        (Format::Glb, j, b)
    } else {
        (Format::Gltf, bytes, None)
    };
    let name = format.name();
    let json = json.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(json);
    if json.starts_with(b"glTF") {
        return Err(perr(name, None, "the JSON chunk is itself a GLB container"));
    }
    let doc = parse_document(json).map_err(|m| perr(name, None, m))?;
    let mut buffers = Vec::new();
    for buf in doc.buffers() {
        let data: Cow<[u8]> = match buf.source() {
            Source::Bin => Cow::Borrowed(blob.ok_or_else(|| {
                perr(name, None, format!("buffer {} refers to a GLB binary chunk, but there is none", buf.index()))
            })?),
            Source::Uri(uri) => {
                Cow::Owned(data_uri(uri).map_err(|m| perr(name, None, format!("buffer {}: {m}", buf.index())))?)
            }
        };
        if data.len() < buf.length() {
            return Err(perr(
                name,
                None,
                format!("buffer {} has {} bytes, byteLength says {}", buf.index(), data.len(), buf.length()),
            ));
        }
        buffers.push(data);
    }
    let reader = Reader { name, buffers };
    let mut b = Builder {
        reader: &reader,
        positions: Vec::new(),
        faces: Vec::new(),
        max_raw_vertices: opts.max_vertices.max(opts.max_faces.saturating_mul(3)),
        max_faces: opts.max_faces,
    };
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    if let Some(scene) = scene {
        b.walk(&doc, scene.nodes().collect())?;
    } else if doc.nodes().len() > 0 {
        let mut is_child = vec![false; doc.nodes().len()];
        for n in doc.nodes() {
            for c in n.children() {
                is_child[c.index()] = true;
            }
        }
        let roots = doc.nodes().filter(|n| !is_child[n.index()]).collect();
        b.walk(&doc, roots)?;
    } else {
        for mesh in doc.meshes() {
            b.emit_mesh(mesh, DMat4::IDENTITY)?;
        }
    }
    let Builder { positions, faces, .. } = b;
    if faces.is_empty() {
        return Err(perr(name, None, "no triangle primitives in the scene"));
    }
    Ok((Raw { positions, faces, triangulated: 0, weldable: true }, format))
}
