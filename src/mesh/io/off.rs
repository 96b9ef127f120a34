//! Object File Format: an `OFF` header (also `COFF`, `NOFF`, `CNOFF`, `STOFF`, ...), a counts line
//! `#V #F #E` (may share the header line), #V vertex lines (first 3 numbers used, colours / normals /
//! texture coordinates ignored) and #F face lines `n i_1 .. i_n [colour]` with 0-based indices. `#` starts a
//! comment; blank lines are skipped. Binary OFF and 4D / n-dimensional OFF are refused.

use std::fmt::Write as _;

use super::text::{cap, check_limit, parse_f64, parse_usize, perr, push_polygon, show, strip_comment, tokens, Lines};
use super::{Raw, ReadOptions};
use crate::error::Result;
use crate::math::Vec3;
use crate::mesh::TriMesh;

const NAME: &str = "OFF";

/// Whether `tok` is an OFF header keyword: `[ST][C][N][4][n]OFF`.
pub(crate) fn is_off_keyword(tok: &[u8]) -> bool {
    let Some(prefix) = tok.strip_suffix(b"OFF") else { return false };
    let mut rest = prefix;
    for part in [&b"ST"[..], b"C", b"N", b"4", b"n"] {
        if let Some(r) = rest.strip_prefix(part) {
            rest = r;
        }
    }
    rest.is_empty()
}

/// Meaningful lines: comments stripped, blank lines skipped.
fn next_content<'a>(lines: &mut Lines<'a>) -> Option<(usize, &'a [u8])> {
    for (n, line) in lines.by_ref() {
        let l = strip_comment(line);
        if tokens(l).next().is_some() {
            return Some((n, l));
        }
    }
    None
}

pub(crate) fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let mut lines = Lines::new(body);
    let (hline, header) =
        next_content(&mut lines).ok_or_else(|| perr(NAME, None, "empty file (no OFF header)"))?;
    let mut htoks = tokens(header);
    let key = htoks.next().unwrap_or_default();
    if !is_off_keyword(key) {
        return Err(perr(NAME, Some(hline), format!("expected an OFF header, found '{}'", show(key))));
    }
    let key_body = &key[..key.len() - 3];
    if key_body.contains(&b'4') || key_body.contains(&b'n') {
        return Err(perr(NAME, Some(hline), "4D / n-dimensional OFF is not supported"));
    }
    // Counts: rest of the header line, else the next meaningful line.
    let mut count_toks: Vec<&[u8]> = htoks.collect();
    if count_toks.first() == Some(&&b"BINARY"[..]) {
        return Err(perr(NAME, Some(hline), "binary OFF is not supported"));
    }
    let mut cline = hline;
    if count_toks.is_empty() {
        let (n, l) = next_content(&mut lines).ok_or_else(|| perr(NAME, None, "missing the counts line"))?;
        cline = n;
        count_toks = tokens(l).collect();
    }
    if count_toks.len() < 2 {
        return Err(perr(NAME, Some(cline), "counts line needs '#vertices #faces [#edges]'"));
    }
    let count = |t: &[u8], what: &str| {
        parse_usize(t).ok_or_else(|| perr(NAME, Some(cline), format!("bad {what} count '{}'", show(t))))
    };
    let nv = count(count_toks[0], "vertex")?;
    let nf = count(count_toks[1], "face")?;
    check_limit("vertices", nv as u64, opts.max_vertices)?;
    check_limit("faces", nf as u64, opts.max_faces)?;

    let remaining = body.len().saturating_sub(lines.offset());
    // "0 0 0\n" = 6 bytes per vertex at least; "3 0 1 2\n" = 8 per face.
    let mut positions = Vec::with_capacity(cap(nv as u64, remaining, 6));
    for v in 0..nv {
        let (n, l) = next_content(&mut lines).ok_or_else(|| {
            perr(NAME, None, format!("truncated: file ends after {v} of {nv} vertices"))
        })?;
        let mut t = tokens(l);
        let mut xyz = [0.0f64; 3];
        for (k, c) in xyz.iter_mut().enumerate() {
            let tok = t.next().ok_or_else(|| {
                perr(NAME, Some(n), format!("vertex {v} has {k} coordinates, expected 3"))
            })?;
            *c = parse_f64(tok)
                .ok_or_else(|| perr(NAME, Some(n), format!("vertex {v}: bad coordinate '{}'", show(tok))))?;
        }
        positions.push(Vec3::new(xyz[0], xyz[1], xyz[2]));
    }
    let remaining = body.len().saturating_sub(lines.offset());
    let mut faces = Vec::with_capacity(cap(nf as u64, remaining, 8));
    let mut triangulated = 0;
    let mut poly = Vec::new();
    for f in 0..nf {
        let (n, l) = next_content(&mut lines).ok_or_else(|| {
            perr(NAME, None, format!("truncated: file ends after {f} of {nf} faces"))
        })?;
        let mut t = tokens(l);
        let first = t.next().unwrap_or_default();
        let k = parse_usize(first)
            .ok_or_else(|| perr(NAME, Some(n), format!("face {f}: bad vertex count '{}'", show(first))))?;
        if k < 3 {
            return Err(perr(NAME, Some(n), format!("face {f} has {k} vertices, at least 3 are needed")));
        }
        poly.clear();
        for j in 0..k {
            let tok = t.next().ok_or_else(|| {
                perr(NAME, Some(n), format!("face {f} lists {j} of its {k} vertex indices"))
            })?;
            let i = parse_usize(tok)
                .ok_or_else(|| perr(NAME, Some(n), format!("face {f}: bad vertex index '{}'", show(tok))))?;
            if i >= nv {
                return Err(perr(
                    NAME,
                    Some(n),
                    format!("face {f} refers to vertex {i}, but there are only {nv} vertices"),
                ));
            }
            poly.push(i);
        }
        push_polygon(&mut faces, &poly, &mut triangulated, opts.max_faces)?;
    }
    Ok(Raw { positions, faces, triangulated, weldable: false })
}

pub(crate) fn write(mesh: &TriMesh) -> Vec<u8> {
    let mut s = String::with_capacity(mesh.positions.len() * 64 + mesh.faces.len() * 24);
    let _ = writeln!(s, "OFF\n{} {} 0", mesh.positions.len(), mesh.faces.len());
    for p in &mesh.positions {
        let _ = writeln!(s, "{:?} {:?} {:?}", p.x, p.y, p.z);
    }
    for [a, b, c] in &mesh.faces {
        let _ = writeln!(s, "3 {a} {b} {c}");
    }
    s.into_bytes()
}
