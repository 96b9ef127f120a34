//! STL, binary (80-byte header, `u32` triangle count, 50 bytes per triangle) and ASCII
//! (`solid` / `facet normal` / `outer loop` / `vertex x y z` / `endloop` / `endfacet` / `endsolid`).
//!
//! Every facet contributes three corners (file vertex `3 * facet + corner`); the shared post-processing
//! welds exactly equal positions when [`ReadOptions::weld_stl`] is set. Stored normals are ignored
//! (winding defines orientation). A binary file is recognised by its size (`84 + 50 n` bytes, trailing
//! bytes allowed only when the file does not start with `solid`).

use super::text::{check_limit, parse_f64, perr, push_polygon, show, Tokens};
use super::{Raw, ReadOptions};
use crate::error::Result;
use crate::math::Vec3;

const NAME: &str = "STL";

/// Binary STL triangle count from the header, if the file is at least 84 bytes long.
fn binary_count(bytes: &[u8]) -> Option<u64> {
    let c = bytes.get(80..84)?;
    Some(u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64)
}

/// Whether the file size is exactly that of a binary STL with the triangle count in its header.
pub(crate) fn is_binary_stl(bytes: &[u8]) -> bool {
    binary_count(bytes).is_some_and(|n| n > 0 && 84 + 50 * n == bytes.len() as u64)
}

fn starts_with_solid(bytes: &[u8]) -> bool {
    let start = bytes.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(bytes.len());
    bytes[start..].len() >= 5 && bytes[start..start + 5].eq_ignore_ascii_case(b"solid")
}

pub(crate) fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    if is_binary_stl(bytes) || !starts_with_solid(bytes) {
        read_binary(bytes, opts)
    } else {
        read_ascii(bytes, opts)
    }
}

fn read_binary(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    let n = binary_count(bytes).ok_or_else(|| {
        perr(NAME, None, format!("binary STL needs an 84-byte header, the file has {} bytes", bytes.len()))
    })?;
    let need = 84 + 50 * n;
    if (bytes.len() as u64) < need {
        return Err(perr(
            NAME,
            None,
            format!(
                "truncated binary STL: the header announces {n} triangles ({need} bytes), the file has {} bytes",
                bytes.len()
            ),
        ));
    }
    // After the size check, so that a file that is not an STL at all (random bytes) is reported as such
    // rather than as too large.
    check_limit("faces", n, opts.max_faces)?;
    let n = n as usize; // <= max_faces
    let mut positions = Vec::with_capacity(3 * n);
    let mut faces = Vec::with_capacity(n);
    let f32_at = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64;
    for t in 0..n {
        let base = 84 + 50 * t + 12; // skip the normal
        for c in 0..3 {
            let o = base + 12 * c;
            positions.push(Vec3::new(f32_at(o), f32_at(o + 4), f32_at(o + 8)));
        }
        faces.push([3 * t, 3 * t + 1, 3 * t + 2]);
    }
    Ok(Raw { positions, faces, triangulated: 0, weldable: true })
}

fn read_ascii(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    let mut t = Tokens::new(bytes, 0, 1);
    let mut positions: Vec<Vec3> = Vec::with_capacity(bytes.len() / 64);
    let mut faces: Vec<[usize; 3]> = Vec::with_capacity(bytes.len() / 200);
    let mut triangulated = 0;
    let mut facet: Option<(usize, Vec<usize>)> = None; // (line of 'facet', corner vertices)
    let mut in_solid = false;
    let mut facets = 0usize;
    let number = |t: &mut Tokens, what: &str| -> Result<f64> {
        let line = t.line();
        let (line, tok) =
            t.next_token().ok_or_else(|| perr(NAME, Some(line), format!("file ends inside {what}")))?;
        parse_f64(tok).ok_or_else(|| perr(NAME, Some(line), format!("bad number '{}' in {what}", show(tok))))
    };
    while let Some((line, tok)) = t.next_token() {
        let lower = tok.to_ascii_lowercase();
        match lower.as_slice() {
            b"solid" => {
                if facet.is_some() {
                    return Err(perr(NAME, Some(line), "'solid' inside a facet"));
                }
                in_solid = true;
                t.skip_line(); // the solid's name
            }
            b"endsolid" => {
                if facet.is_some() {
                    return Err(perr(NAME, Some(line), "'endsolid' inside a facet"));
                }
                in_solid = false;
                t.skip_line();
            }
            b"facet" => {
                if !in_solid {
                    return Err(perr(NAME, Some(line), "'facet' outside 'solid' ... 'endsolid'"));
                }
                if facet.is_some() {
                    return Err(perr(NAME, Some(line), "'facet' before the previous 'endfacet'"));
                }
                // The face limit first, so that a file over it is reported as too many faces.
                check_limit("faces", faces.len() as u64 + 1, opts.max_faces)?;
                facet = Some((line, Vec::with_capacity(3)));
                // Optional "normal nx ny nz" (ignored).
                let mut peek = t.clone();
                if peek.next_token().is_some_and(|(_, w)| w.eq_ignore_ascii_case(b"normal")) {
                    t = peek;
                    for _ in 0..3 {
                        number(&mut t, "a facet normal")?;
                    }
                }
            }
            b"outer" | b"loop" | b"endloop" => {
                if facet.is_none() {
                    return Err(perr(NAME, Some(line), format!("'{}' outside a facet", show(tok))));
                }
            }
            b"vertex" => {
                let Some((_, corners)) = facet.as_mut() else {
                    return Err(perr(NAME, Some(line), "'vertex' outside a facet"));
                };
                let x = number(&mut t, "a vertex")?;
                let y = number(&mut t, "a vertex")?;
                let z = number(&mut t, "a vertex")?;
                check_limit("facet corners (3 x max_faces)", positions.len() as u64 + 1, opts.max_faces.saturating_mul(3))?;
                corners.push(positions.len());
                positions.push(Vec3::new(x, y, z));
            }
            b"endfacet" => {
                let Some((fline, corners)) = facet.take() else {
                    return Err(perr(NAME, Some(line), "'endfacet' without 'facet'"));
                };
                if corners.len() < 3 {
                    return Err(perr(
                        NAME,
                        Some(fline),
                        format!("facet {facets} has {} vertices, 3 are needed", corners.len()),
                    ));
                }
                push_polygon(&mut faces, &corners, &mut triangulated, opts.max_faces)?;
                facets += 1;
            }
            _ => {
                return Err(perr(NAME, Some(line), format!("unexpected '{}' in ASCII STL", show(tok))));
            }
        }
    }
    if facet.is_some() {
        return Err(perr(NAME, None, "truncated: the file ends inside a facet"));
    }
    if faces.is_empty() {
        return Err(perr(NAME, None, "no facets"));
    }
    Ok(Raw { positions, faces, triangulated, weldable: true })
}
