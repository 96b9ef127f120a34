//! Stanford PLY, ASCII and binary (little and big endian), format 1.0.
//!
//! Vertices come from the `vertex` element's `x`, `y`, `z` properties (any scalar type); faces from the
//! `face` element's `vertex_indices` (or `vertex_index`, else its first list) property, with any integer
//! count type. Every other element and property is parsed and ignored.

use super::text::{cap, check_limit, perr, push_polygon, show, tokens, Lines, Tokens};
use super::{Raw, ReadOptions};
use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::mesh::TriMesh;

const NAME: &str = "PLY";

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(tok: &[u8]) -> Option<Scalar> {
        Some(match tok {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar { ty: Scalar, name: Vec<u8> },
    List { count: Scalar, item: Scalar, name: Vec<u8> },
}

impl Property {
    fn name(&self) -> &[u8] {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Debug, Clone)]
struct Element {
    name: Vec<u8>,
    count: u64,
    props: Vec<Property>,
    line: usize,
}

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

/// The body's value stream.
enum Data<'a> {
    Ascii(Tokens<'a>),
    Binary { data: &'a [u8], pos: usize, big: bool },
}

impl Data<'_> {
    /// Reads one value of type `ty` as `f64` (exact for every PLY type). Err: (line, message).
    fn read(&mut self, ty: Scalar) -> std::result::Result<f64, (Option<usize>, String)> {
        match self {
            Data::Ascii(t) => {
                let line = t.line();
                let (line, tok) =
                    t.next_token().ok_or_else(|| (Some(line), "unexpected end of data".to_string()))?;
                let s = std::str::from_utf8(tok).ok();
                let v = if ty.is_integer() {
                    // Integers; "3.0" is tolerated (integrality is checked where it matters).
                    s.and_then(|s| s.parse::<i64>().ok().map(|v| v as f64).or_else(|| s.parse::<f64>().ok()))
                } else {
                    s.and_then(|s| s.parse::<f64>().ok())
                };
                v.ok_or_else(|| (Some(line), format!("bad number '{}'", show(tok))))
            }
            Data::Binary { data, pos, big } => {
                let n = ty.size();
                let Some(b) = data.get(*pos..*pos + n) else {
                    return Err((None, format!("unexpected end of data at byte {}", *pos)));
                };
                *pos += n;
                let mut a = [0u8; 8];
                a[..n].copy_from_slice(b);
                if *big {
                    a[..n].reverse();
                }
                Ok(match ty {
                    Scalar::I8 => a[0] as i8 as f64,
                    Scalar::U8 => a[0] as f64,
                    Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
                    Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
                    Scalar::F64 => f64::from_le_bytes(a),
                })
            }
        }
    }

    fn remaining(&self, total: usize) -> usize {
        match self {
            Data::Ascii(_) => total,
            Data::Binary { data, pos, .. } => data.len().saturating_sub(*pos),
        }
    }
}

/// A non-negative integral value as `usize`.
fn as_index(v: f64) -> Option<usize> {
    if v >= 0.0 && v.fract() == 0.0 && v <= u32::MAX as f64 {
        Some(v as usize)
    } else {
        None
    }
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
    body_line: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header> {
    let mut lines = Lines::new(bytes);
    match lines.next() {
        Some((_, l)) if l.trim_ascii() == b"ply" => {}
        _ => return Err(perr(NAME, Some(1), "missing the 'ply' magic line")),
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((n, line)) = lines.next() else {
            return Err(perr(NAME, None, "header has no 'end_header' line"));
        };
        let mut t = tokens(line);
        let Some(key) = t.next() else { continue };
        match key {
            b"end_header" => {
                let encoding = encoding.ok_or_else(|| perr(NAME, Some(n), "header has no 'format' line"))?;
                return Ok(Header { encoding, elements, body_start: lines.offset(), body_line: n + 1 });
            }
            b"comment" | b"obj_info" => {}
            b"format" => {
                let kind = t.next().unwrap_or_default();
                encoding = Some(match kind {
                    b"ascii" => Encoding::Ascii,
                    b"binary_little_endian" => Encoding::Little,
                    b"binary_big_endian" => Encoding::Big,
                    _ => return Err(perr(NAME, Some(n), format!("unknown format '{}'", show(kind)))),
                });
                let version = t.next().unwrap_or_default();
                if version != b"1.0" && version != b"1" {
                    return Err(perr(NAME, Some(n), format!("unsupported version '{}'", show(version))));
                }
            }
            b"element" => {
                let name = t.next().ok_or_else(|| perr(NAME, Some(n), "element without a name"))?;
                let ctok = t.next().unwrap_or_default();
                let count = std::str::from_utf8(ctok)
                    .ok()
                    .and_then(|s| s.parse::<u64>().ok())
                    .ok_or_else(|| perr(NAME, Some(n), format!("bad element count '{}'", show(ctok))))?;
                elements.push(Element { name: name.to_vec(), count, props: Vec::new(), line: n });
            }
            b"property" => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| perr(NAME, Some(n), "property before any element"))?;
                let ty = t.next().unwrap_or_default();
                let bad_type = |tok: &[u8]| perr(NAME, Some(n), format!("unknown property type '{}'", show(tok)));
                let prop = if ty == b"list" {
                    let ct = t.next().unwrap_or_default();
                    let count = Scalar::parse(ct).ok_or_else(|| bad_type(ct))?;
                    if !count.is_integer() {
                        return Err(perr(NAME, Some(n), "list count type must be an integer type"));
                    }
                    let it = t.next().unwrap_or_default();
                    let item = Scalar::parse(it).ok_or_else(|| bad_type(it))?;
                    let name = t.next().ok_or_else(|| perr(NAME, Some(n), "property without a name"))?;
                    Property::List { count, item, name: name.to_vec() }
                } else {
                    let ty = Scalar::parse(ty).ok_or_else(|| bad_type(ty))?;
                    let name = t.next().ok_or_else(|| perr(NAME, Some(n), "property without a name"))?;
                    Property::Scalar { ty, name: name.to_vec() }
                };
                el.props.push(prop);
            }
            other => {
                return Err(perr(NAME, Some(n), format!("unknown header keyword '{}'", show(other))));
            }
        }
    }
}

pub(crate) fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Raw> {
    let header = parse_header(bytes)?;
    let vertex_el = header.elements.iter().position(|e| e.name == b"vertex");
    let face_el = header.elements.iter().position(|e| e.name == b"face");
    let Some(vertex_el) = vertex_el else { return Err(perr(NAME, None, "no 'vertex' element")) };
    let Some(face_el) = face_el else { return Err(perr(NAME, None, "no 'face' element (point clouds are not meshes)")) };

    let v = &header.elements[vertex_el];
    check_limit("vertices", v.count, opts.max_vertices)?;
    check_limit("faces", header.elements[face_el].count, opts.max_faces)?;
    let find = |el: &Element, want: &[u8]| {
        el.props.iter().position(|p| matches!(p, Property::Scalar { name, .. } if name == want))
    };
    let (Some(px), Some(py), Some(pz)) = (find(v, b"x"), find(v, b"y"), find(v, b"z")) else {
        return Err(perr(NAME, Some(v.line), "the vertex element needs scalar x, y and z properties"));
    };
    let f = &header.elements[face_el];
    let findex = f
        .props
        .iter()
        .position(|p| matches!(p, Property::List { .. }) && (p.name() == b"vertex_indices" || p.name() == b"vertex_index"))
        .or_else(|| f.props.iter().position(|p| matches!(p, Property::List { .. })))
        .ok_or_else(|| perr(NAME, Some(f.line), "the face element has no list property of vertex indices"))?;

    let body = &bytes[header.body_start..];
    let total = body.len();
    let mut data = match header.encoding {
        Encoding::Ascii => Data::Ascii(Tokens::new(body, 0, header.body_line)),
        Encoding::Little => Data::Binary { data: body, pos: 0, big: false },
        Encoding::Big => Data::Binary { data: body, pos: 0, big: true },
    };

    let mut positions: Vec<Vec3> = Vec::new();
    let mut faces: Vec<[usize; 3]> = Vec::new();
    let mut triangulated = 0;
    let mut poly: Vec<usize> = Vec::new();
    let mut values: Vec<f64> = Vec::new();
    for (ei, el) in header.elements.iter().enumerate() {
        if el.props.is_empty() || el.count == 0 {
            continue; // consumes no data
        }
        let ename = show(&el.name);
        // Each item takes at least one byte (binary) or two (ASCII: digit + separator) per property.
        let min_item = el.props.len() * if header.encoding == Encoding::Ascii { 2 } else { 1 };
        if ei == vertex_el {
            positions.reserve(cap(el.count, data.remaining(total), min_item));
        } else if ei == face_el {
            faces.reserve(cap(el.count, data.remaining(total), min_item));
        }
        for item in 0..el.count {
            let ctx = |(line, msg): (Option<usize>, String)| -> Error {
                perr(NAME, line, format!("element '{ename}' item {item} of {}: {msg}", el.count))
            };
            values.clear();
            for (pi, prop) in el.props.iter().enumerate() {
                match prop {
                    Property::Scalar { ty, .. } => values.push(data.read(*ty).map_err(ctx)?),
                    Property::List { count, item: ity, .. } => {
                        let line = match &data {
                            Data::Ascii(t) => Some(t.line()),
                            Data::Binary { .. } => None,
                        };
                        let c = data.read(*count).map_err(ctx)?;
                        let k = as_index(c).ok_or_else(|| ctx((line, format!("bad list length {c}"))))?;
                        let take = ei == face_el && pi == findex;
                        if take {
                            poly.clear();
                        }
                        for _ in 0..k {
                            let x = data.read(*ity).map_err(ctx)?;
                            if take {
                                let i = as_index(x)
                                    .ok_or_else(|| ctx((line, format!("bad vertex index {x}"))))?;
                                poly.push(i);
                            }
                        }
                        if take {
                            if k < 3 {
                                return Err(ctx((line, format!("face has {k} vertices, at least 3 are needed"))));
                            }
                            let nv = header.elements[vertex_el].count;
                            if let Some(&bad) = poly.iter().find(|&&i| i as u64 >= nv) {
                                return Err(ctx((
                                    line,
                                    format!("face refers to vertex {bad}, but there are only {nv} vertices"),
                                )));
                            }
                            push_polygon(&mut faces, &poly, &mut triangulated, opts.max_faces)?;
                        }
                        values.push(0.0);
                    }
                }
            }
            if ei == vertex_el {
                positions.push(Vec3::new(values[px], values[py], values[pz]));
            }
        }
    }
    Ok(Raw { positions, faces, triangulated, weldable: false })
}

/// Binary little-endian PLY with `double` coordinates and `uchar` / `int` face lists.
pub(crate) fn write(mesh: &TriMesh) -> Result<Vec<u8>> {
    if mesh.positions.len() > i32::MAX as usize {
        return Err(Error::TooLarge {
            what: "vertices (PLY int indices)",
            actual: mesh.positions.len() as u64,
            limit: i32::MAX as u64,
        });
    }
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by cubecorr\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.faces.len()
    );
    let mut out = Vec::with_capacity(header.len() + mesh.positions.len() * 24 + mesh.faces.len() * 13);
    out.extend_from_slice(header.as_bytes());
    for p in &mesh.positions {
        for c in [p.x, p.y, p.z] {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for face in &mesh.faces {
        out.push(3);
        for &i in face {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    Ok(out)
}
