//! The PLY mesh format (Polygon File Format, Stanford Triangle Format): a text header
//! (`ply`, `format ascii|binary_little_endian|binary_big_endian 1.0`, `element NAME COUNT`
//! lines each followed by its `property TYPE NAME` or `property list COUNT_TYPE TYPE NAME`
//! lines, `end_header`), then the elements in header order, one per line or packed in binary.
//! The header grammar and the typed decoding of each element are the `ply-rs-bw` crate's; this
//! module walks the elements itself so that an error names the line (text) or byte offset
//! (binary) where it happened, and so that sizes are checked against the file before anything
//! is allocated.
//!
//! A mesh needs an element `vertex` with `x`, `y`, `z` (any numeric type) and may have an
//! element `face` with a list `vertex_indices` (or `vertex_index`). Other properties (normals,
//! colours) and other elements are read past and ignored.
//!
//! ```
//! use swarm_bench::pointcloud::{ply, Mesh};
//! let mesh = Mesh::new(vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]], vec![vec![0, 1, 2]])?;
//! for encoding in [ply::Encoding::Ascii, ply::Encoding::LittleEndian, ply::Encoding::BigEndian] {
//!     assert_eq!(ply::parse(&ply::to_bytes(&mesh, encoding), "tri.ply")?, mesh);
//! }
//! # Ok::<(), swarm_bench::pointcloud::MeshError>(())
//! ```

use super::mesh::{Location, Mesh, MeshError, MAX_FACE_VERTICES, MAX_MESH_ELEMENTS};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{
    ElementDef, Encoding as PlyEncoding, Property, PropertyAccess, PropertyType, ScalarType,
};
use std::fmt::Write as _;

/// How a PLY file's elements are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// One element per text line.
    Ascii,
    /// Packed binary, least significant byte first.
    LittleEndian,
    /// Packed binary, most significant byte first.
    BigEndian,
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

fn list(p: Property) -> Option<Vec<i64>> {
    fn all<T: Into<i64>>(v: Vec<T>) -> Vec<i64> {
        v.into_iter().map(Into::into).collect()
    }
    Some(match p {
        Property::ListChar(v) => all(v),
        Property::ListUChar(v) => all(v),
        Property::ListShort(v) => all(v),
        Property::ListUShort(v) => all(v),
        Property::ListInt(v) => all(v),
        Property::ListUInt(v) => all(v),
        _ => return None,
    })
}

/// One decoded element: the coordinates of a vertex, the indices of a face, or nothing.
#[derive(Default)]
struct Element {
    xyz: [Option<f64>; 3],
    indices: Option<Vec<i64>>,
}

impl PropertyAccess for Element {
    fn new() -> Self {
        Element::default()
    }
    fn set_property(&mut self, name: &str, p: Property) {
        match name {
            "x" => self.xyz[0] = scalar(&p),
            "y" => self.xyz[1] = scalar(&p),
            "z" => self.xyz[2] = scalar(&p),
            "vertex_indices" | "vertex_index" => self.indices = list(p),
            _ => {}
        }
    }
}

/// The fewest bytes one element takes in binary (a list at least its count).
fn min_binary_size(def: &ElementDef) -> usize {
    let size = |t: &ScalarType| match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    };
    def.properties
        .values()
        .map(|p| match &p.data_type {
            PropertyType::Scalar(t) => size(t),
            PropertyType::List(c, _) => size(c),
        })
        .sum()
}

/// Reads a PLY file's bytes; `file` names it in errors.
pub fn parse(bytes: &[u8], file: &str) -> Result<Mesh, MeshError> {
    let err = |at, what: String| MeshError::parse(file, at, what);
    if !bytes.starts_with(b"ply") {
        return Err(err(
            Location::Line(1),
            "not a PLY file: it does not start with the line `ply`".into(),
        ));
    }
    let parser = Parser::<Element>::new();
    let mut rest = bytes;
    let header = parser.read_header(&mut rest).map_err(|e| {
        // the failing line is the last one the header reader consumed
        let used = &bytes[..bytes.len() - rest.len()];
        let line =
            used.iter().filter(|&&b| b == b'\n').count() + usize::from(!used.ends_with(b"\n"));
        let msg = e.to_string();
        let first = msg.lines().next().unwrap_or("");
        let first = first
            .split_once(": ")
            .filter(|(l, _)| l.starts_with("Line "))
            .map_or(first, |(_, m)| m);
        err(Location::Line(line.max(1)), format!("bad header: {first}"))
    })?;
    let header_len = bytes.len() - rest.len();
    let header_lines = bytes[..header_len].iter().filter(|&&b| b == b'\n').count();
    let vertex_def = header
        .elements
        .get("vertex")
        .ok_or_else(|| err(Location::Line(1), "the header declares no `vertex` element".into()))?;
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        match vertex_def.properties.get(*axis).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(_)) => {}
            Some(PropertyType::List(..)) => {
                return Err(err(Location::Line(1), format!("vertex property {axis} is a list")))
            }
            None => {
                return Err(err(
                    Location::Line(1),
                    format!("the vertex element has no property {}", ["x", "y", "z"][i]),
                ))
            }
        }
    }
    let mut total = 0usize;
    for def in header.elements.values() {
        if def.count > MAX_MESH_ELEMENTS {
            return Err(err(
                Location::Line(1),
                format!(
                    "element {} declares {} entries: more than the limit of {MAX_MESH_ELEMENTS}",
                    def.name, def.count
                ),
            ));
        }
        total = total.saturating_add(match header.encoding {
            PlyEncoding::Ascii => def.count,
            _ => def.count.saturating_mul(min_binary_size(def).max(1)),
        });
    }
    // every element takes a line or its bytes: counts beyond the file are refused before allocating
    let room = match header.encoding {
        PlyEncoding::Ascii => {
            rest.iter().filter(|&&b| b == b'\n').count()
                + usize::from(!rest.is_empty() && !rest.ends_with(b"\n"))
        }
        _ => rest.len(),
    };
    if total > room {
        let unit = if header.encoding == PlyEncoding::Ascii { "lines" } else { "bytes" };
        return Err(err(
            Location::Byte(header_len),
            format!(
                "the header's element counts need at least {total} {unit}, but the file has \
                {room} after the header"
            ),
        ));
    }
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let mut text_lines = match header.encoding {
        PlyEncoding::Ascii => {
            let text = std::str::from_utf8(rest).map_err(|e| {
                let line = header_lines
                    + rest[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count()
                    + 1;
                err(Location::Line(line), "an ASCII PLY body that is not text".into())
            })?;
            Some(text.lines().enumerate().map(move |(i, l)| (header_lines + i + 1, l)))
        }
        _ => None,
    };
    for def in header.elements.values() {
        let kind = def.name.as_str();
        for i in 0..def.count {
            let (at, element) = match &mut text_lines {
                Some(lines) => {
                    let (line, l) = lines.next().ok_or_else(|| {
                        err(
                            Location::Line(header_lines + 1),
                            format!("the file ends before {kind} {i}"),
                        )
                    })?;
                    let e = parser.read_ascii_element(l, def).map_err(|e| {
                        err(Location::Line(line), format!("{kind} {i}: {}", first_line(&e)))
                    })?;
                    (Location::Line(line), e)
                }
                None => {
                    let at = Location::Byte(bytes.len() - rest.len());
                    let e = match header.encoding {
                        PlyEncoding::BinaryBigEndian => {
                            parser.read_big_endian_element(&mut rest, def)
                        }
                        _ => parser.read_little_endian_element(&mut rest, def),
                    };
                    let e = e.map_err(|e| {
                        // a read past the end leaves nothing of the file
                        let truncated =
                            e.kind() == std::io::ErrorKind::UnexpectedEof || rest.is_empty();
                        let why = if truncated {
                            "the file ends inside it (truncated)".to_string()
                        } else {
                            first_line(&e)
                        };
                        err(at, format!("{kind} {i}: {why}"))
                    })?;
                    (at, e)
                }
            };
            match kind {
                "vertex" => {
                    let v = element.xyz.map(|c| c.unwrap_or(f64::NAN));
                    if v.iter().any(|c| !c.is_finite()) {
                        return Err(err(at, format!("vertex {i} has a non-finite coordinate")));
                    }
                    vertices.push(v);
                }
                "face" => {
                    let idx = element.indices.ok_or_else(|| {
                        err(
                            at,
                            format!("face {i} has no integer list vertex_indices or vertex_index"),
                        )
                    })?;
                    if idx.len() > MAX_FACE_VERTICES {
                        return Err(err(
                            at,
                            format!(
                                "face {i} has {} vertices: more than the limit \
                            of {MAX_FACE_VERTICES}",
                                idx.len()
                            ),
                        ));
                    }
                    faces.push((at, i, idx));
                }
                _ => {}
            }
        }
    }
    if let Some(lines) = &mut text_lines {
        if let Some((line, _)) = lines.find(|(_, l)| !l.trim().is_empty()) {
            return Err(err(
                Location::Line(line),
                "content after the elements the header declares".into(),
            ));
        }
    }
    let n = vertices.len();
    let faces = faces
        .into_iter()
        .map(|(at, i, idx)| {
            idx.into_iter()
                .map(|j| {
                    u32::try_from(j).ok().filter(|&j| (j as usize) < n).ok_or_else(|| {
                        err(at, format!("face {i} names vertex {j}, but there are {n} vertices"))
                    })
                })
                .collect::<Result<Vec<u32>, _>>()
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Mesh::from_checked(vertices, faces))
}

fn first_line(e: &std::io::Error) -> String {
    e.to_string().lines().next().unwrap_or("").to_string()
}

/// The PLY file of `mesh`: vertices as float `x y z`, faces as `list uchar int vertex_indices`
/// (faces of more than 255 vertices as `list int int`).
pub fn to_bytes(mesh: &Mesh, encoding: Encoding) -> Vec<u8> {
    let wide = mesh.faces().iter().any(|f| f.len() > 255);
    let format = match encoding {
        Encoding::Ascii => "ascii",
        Encoding::LittleEndian => "binary_little_endian",
        Encoding::BigEndian => "binary_big_endian",
    };
    let mut h = format!("ply\nformat {format} 1.0\nelement vertex {}\n", mesh.vertices().len());
    h.push_str("property float x\nproperty float y\nproperty float z\n");
    let _ = write!(
        h,
        "element face {}\nproperty list {} int vertex_indices\nend_header\n",
        mesh.faces().len(),
        if wide { "int" } else { "uchar" }
    );
    let mut out = h.into_bytes();
    match encoding {
        Encoding::Ascii => out.extend(super::mesh::text_body(mesh).into_bytes()),
        Encoding::LittleEndian | Encoding::BigEndian => {
            let le = encoding == Encoding::LittleEndian;
            let put = |out: &mut Vec<u8>, b4: [u8; 4]| {
                out.extend(if le { b4 } else { [b4[3], b4[2], b4[1], b4[0]] })
            };
            for v in mesh.vertices() {
                for c in v {
                    put(&mut out, (*c as f32).to_le_bytes());
                }
            }
            for f in mesh.faces() {
                if wide {
                    put(&mut out, (f.len() as i32).to_le_bytes());
                } else {
                    out.push(f.len() as u8);
                }
                for &i in f {
                    put(&mut out, (i as i32).to_le_bytes());
                }
            }
        }
    }
    out
}
