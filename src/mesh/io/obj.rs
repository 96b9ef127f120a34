//! Wavefront OBJ: `v x y z [w | r g b]`, `f` with `a`, `a/b`, `a//c`, `a/b/c` corners, 1-based or negative
//! (relative) indices, `#` comments, `\r\n` line ends and `\` line continuations. Texture coordinates,
//! normals, groups, materials, lines and points are ignored.

use std::fmt::Write as _;

use super::text::{check_limit, parse_f64, parse_i64, perr, push_polygon, show, strip_comment, tokens, Lines};
use super::{Raw, ReadOptions};
use crate::error::Result;
use crate::math::Vec3;
use crate::mesh::TriMesh;

const NAME: &str = "OBJ";

/// Whether a line's first token is an OBJ keyword (used by [`super::Format::sniff`]).
pub(crate) fn is_obj_keyword(tok: &[u8]) -> bool {
    matches!(
        tok,
        b"v" | b"vt" | b"vn" | b"vp" | b"f" | b"o" | b"g" | b"s" | b"l" | b"p" | b"mtllib" | b"usemtl"
    )
}

pub(crate) fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    if let Some(pos) = bytes.iter().position(|&b| b == 0) {
        return Err(perr(NAME, None, format!("binary data (a NUL byte at offset {pos}) in a text file")));
    }
    // A vertex line needs at least "v 0 0 0\n" = 8 bytes, a face line "f 1 2 3\n".
    let mut positions: Vec<Vec3> = Vec::with_capacity(bytes.len() / 32);
    let mut faces: Vec<[usize; 3]> = Vec::with_capacity(bytes.len() / 32);
    let mut triangulated = 0;
    let mut poly: Vec<usize> = Vec::new();
    // Largest positive index seen, with its line and face: checked against the final vertex count
    // (forward references are legal in practice).
    let mut max_ref: Option<(usize, usize, usize)> = None; // (index 0-based, line, face)
    let mut file_face = 0usize;

    let mut joined: Vec<u8> = Vec::new();
    let mut joined_start = 0usize;
    let mut lines = Lines::new(bytes);
    loop {
        let Some((line_no, raw_line)) = lines.next() else {
            if joined.is_empty() {
                break;
            }
            // A continuation on the last line: process what was collected.
            let logical = std::mem::take(&mut joined);
            process_line(
                &logical, joined_start, &mut positions, &mut faces, &mut poly, &mut triangulated,
                &mut max_ref, &mut file_face, opts,
            )?;
            break;
        };
        let trimmed_end = raw_line.iter().rposition(|b| !b.is_ascii_whitespace()).map_or(0, |i| i + 1);
        let content = &raw_line[..trimmed_end];
        if let Some(head) = content.strip_suffix(b"\\") {
            if joined.is_empty() {
                joined_start = line_no;
            }
            joined.extend_from_slice(head);
            joined.push(b' ');
            continue;
        }
        let (logical_line, start) = if joined.is_empty() {
            (content, line_no)
        } else {
            joined.extend_from_slice(content);
            (&joined[..], joined_start)
        };
        process_line(
            logical_line, start, &mut positions, &mut faces, &mut poly, &mut triangulated, &mut max_ref,
            &mut file_face, opts,
        )?;
        joined.clear();
    }
    if let Some((index, line, face)) = max_ref {
        if index >= positions.len() {
            return Err(perr(
                NAME,
                Some(line),
                format!(
                    "face {face} refers to vertex {} (1-based), but there are only {} vertices",
                    index + 1,
                    positions.len()
                ),
            ));
        }
    }
    if faces.is_empty() {
        return Err(perr(NAME, None, "no faces (no `f` lines with 3 or more vertices)"));
    }
    Ok(Raw { positions, faces, triangulated, weldable: false })
}

#[allow(clippy::too_many_arguments)]
fn process_line(
    line: &[u8],
    line_no: usize,
    positions: &mut Vec<Vec3>,
    faces: &mut Vec<[usize; 3]>,
    poly: &mut Vec<usize>,
    triangulated: &mut usize,
    max_ref: &mut Option<(usize, usize, usize)>,
    file_face: &mut usize,
    opts: &ReadOptions,
) -> Result<()> {
    let line = strip_comment(line);
    let mut toks = tokens(line);
    let Some(key) = toks.next() else { return Ok(()) };
    match key {
        b"v" => {
            let mut xyz = [0.0f64; 3];
            for (k, c) in xyz.iter_mut().enumerate() {
                let tok = toks.next().ok_or_else(|| {
                    perr(NAME, Some(line_no), format!("vertex has {k} coordinates, expected 3"))
                })?;
                *c = parse_f64(tok).ok_or_else(|| {
                    perr(NAME, Some(line_no), format!("bad vertex coordinate '{}'", show(tok)))
                })?;
            }
            check_limit("vertices", positions.len() as u64 + 1, opts.max_vertices)?;
            positions.push(Vec3::new(xyz[0], xyz[1], xyz[2]));
        }
        b"f" | b"fo" => {
            poly.clear();
            let current = positions.len();
            for tok in toks {
                let first = tok.split(|&b| b == b'/').next().unwrap_or(tok);
                let idx = parse_i64(first).ok_or_else(|| {
                    perr(NAME, Some(line_no), format!("bad face index '{}'", show(tok)))
                })?;
                let resolved = if idx > 0 {
                    let i = (idx - 1) as u64;
                    let i = usize::try_from(i).map_err(|_| {
                        perr(NAME, Some(line_no), format!("face index {idx} out of range"))
                    })?;
                    if max_ref.is_none_or(|(m, _, _)| i > m) {
                        *max_ref = Some((i, line_no, *file_face));
                    }
                    i
                } else if idx < 0 {
                    let back = idx.unsigned_abs();
                    if back > current as u64 {
                        return Err(perr(
                            NAME,
                            Some(line_no),
                            format!(
                                "face {} has relative index {idx}, but only {current} vertices precede it",
                                *file_face
                            ),
                        ));
                    }
                    current - back as usize
                } else {
                    return Err(perr(NAME, Some(line_no), "face index 0 (OBJ indices start at 1)"));
                };
                poly.push(resolved);
            }
            if poly.len() < 3 {
                return Err(perr(
                    NAME,
                    Some(line_no),
                    format!("face {} has {} vertices, at least 3 are needed", *file_face, poly.len()),
                ));
            }
            push_polygon(faces, poly, triangulated, opts.max_faces)?;
            *file_face += 1;
        }
        _ => {}
    }
    Ok(())
}

pub(crate) fn write(mesh: &TriMesh) -> Vec<u8> {
    let mut s = String::with_capacity(mesh.positions.len() * 64 + mesh.faces.len() * 24);
    s.push_str("# written by cubecorr\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:?} {:?} {:?}", p.x, p.y, p.z);
    }
    for [a, b, c] in &mesh.faces {
        let _ = writeln!(s, "f {} {} {}", a + 1, b + 1, c + 1);
    }
    s.into_bytes()
}
