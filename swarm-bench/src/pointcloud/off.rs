//! The OFF mesh format (Object File Format, as ModelNet ships its shapes): a keyword line
//! `OFF`, a line `vertices faces edges`, one line `x y z` per vertex and one line
//! `n i_1 ... i_n` per face. `#` starts a comment; blank lines are skipped; numbers after a
//! vertex's coordinates or a face's indices (colours) are ignored. ModelNet's files that fuse
//! the keyword with the counts (`OFF490 518 0`) are read too.
//!
//! ```
//! use swarm_bench::pointcloud::off;
//! let text = "OFF\n# a triangle\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
//! let mesh = off::parse(text.as_bytes(), "tri.off")?;
//! assert_eq!((mesh.vertices().len(), mesh.faces().len()), (3, 1));
//! assert_eq!(off::parse(&off::to_bytes(&mesh), "again.off")?, mesh);
//! let bad = off::parse(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "bad.off").unwrap_err();
//! assert_eq!(bad.to_string(), "bad.off: line 6: face 0 names vertex 7, but there are 3 vertices");
//! # Ok::<(), swarm_bench::pointcloud::MeshError>(())
//! ```

use super::mesh::{Location, Mesh, MeshError, MAX_FACE_VERTICES, MAX_MESH_ELEMENTS};

/// The lines that carry content, with their 1-based numbers.
fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().filter_map(|(i, l)| {
        let l = l.split('#').next().unwrap_or("").trim();
        (!l.is_empty()).then_some((i + 1, l))
    })
}

fn number<T: std::str::FromStr>(
    file: &str,
    line: usize,
    tok: Option<&str>,
    what: &str,
) -> Result<T, MeshError> {
    let tok = tok.ok_or_else(|| {
        MeshError::parse(file, Location::Line(line), format!("{what} is missing"))
    })?;
    tok.parse().map_err(|_| {
        MeshError::parse(
            file,
            Location::Line(line),
            format!("{what} is not a number of the right kind: {tok:?}"),
        )
    })
}

/// Reads an OFF file's bytes; `file` names it in errors.
pub fn parse(bytes: &[u8], file: &str) -> Result<Mesh, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        MeshError::parse(file, Location::Line(line), "not text (an OFF file is ASCII)")
    })?;
    let mut lines = content_lines(text);
    let (first_line, first) = lines
        .next()
        .ok_or_else(|| MeshError::parse(file, Location::Line(1), "empty file: no OFF header"))?;
    let rest = first.strip_prefix("OFF").ok_or_else(|| {
        MeshError::parse(
            file,
            Location::Line(first_line),
            format!("expected the keyword OFF, found {:?}", short(first)),
        )
    })?;
    // ModelNet's fused header puts the counts on the keyword's line
    let (count_line, counts) = if rest.trim().is_empty() {
        lines.next().ok_or_else(|| {
            MeshError::parse(file, Location::Line(first_line + 1), "the line of counts is missing")
        })?
    } else if rest.starts_with(|c: char| c.is_ascii_digit() || c.is_whitespace()) {
        (first_line, rest)
    } else {
        return Err(MeshError::parse(
            file,
            Location::Line(first_line),
            format!("expected the keyword OFF, found {:?}", short(first)),
        ));
    };
    let mut tok = counts.split_whitespace();
    let nv: usize = number(file, count_line, tok.next(), "the vertex count")?;
    let nf: usize = number(file, count_line, tok.next(), "the face count")?;
    for (n, what) in [(nv, "vertices"), (nf, "faces")] {
        if n > MAX_MESH_ELEMENTS {
            return Err(MeshError::parse(
                file,
                Location::Line(count_line),
                format!("{n} {what}: more than the limit of {MAX_MESH_ELEMENTS}"),
            ));
        }
    }
    // every vertex and face takes a line: a count beyond the lines left is wrong before any
    // allocation
    let lines_left = text.lines().count().saturating_sub(count_line);
    if nv.saturating_add(nf) > lines_left {
        return Err(MeshError::parse(
            file,
            Location::Line(count_line),
            format!(
                "the header declares {nv} vertices and {nf} faces, but only {lines_left} lines \
                follow"
            ),
        ));
    }
    let mut vertices = Vec::with_capacity(nv);
    let mut last_line = count_line;
    for i in 0..nv {
        let (line, l) = lines.next().ok_or_else(|| {
            MeshError::parse(
                file,
                Location::Line(last_line + 1),
                format!("the file ends after {i} of {nv} vertices"),
            )
        })?;
        last_line = line;
        let mut t = l.split_whitespace();
        let mut v = [0.0f64; 3];
        for (d, c) in v.iter_mut().enumerate() {
            *c = number(
                file,
                line,
                t.next(),
                &format!("coordinate {} of vertex {i}", ["x", "y", "z"][d]),
            )?;
            if !c.is_finite() {
                return Err(MeshError::parse(
                    file,
                    Location::Line(line),
                    format!("vertex {i} has a non-finite coordinate"),
                ));
            }
        }
        vertices.push(v);
    }
    let mut faces = Vec::with_capacity(nf);
    for f in 0..nf {
        let (line, l) = lines.next().ok_or_else(|| {
            MeshError::parse(
                file,
                Location::Line(last_line + 1),
                format!("the file ends after {f} of {nf} faces"),
            )
        })?;
        last_line = line;
        let mut t = l.split_whitespace();
        let k: usize = number(file, line, t.next(), &format!("the vertex count of face {f}"))?;
        if k > MAX_FACE_VERTICES {
            return Err(MeshError::parse(
                file,
                Location::Line(line),
                format!("face {f} has {k} vertices: more than the limit of {MAX_FACE_VERTICES}"),
            ));
        }
        let mut face = Vec::with_capacity(k);
        for j in 0..k {
            let i: u32 = number(file, line, t.next(), &format!("index {j} of face {f}"))?;
            if i as usize >= nv {
                return Err(MeshError::parse(
                    file,
                    Location::Line(line),
                    format!("face {f} names vertex {i}, but there are {nv} vertices"),
                ));
            }
            face.push(i);
        }
        faces.push(face);
    }
    if let Some((line, _)) = lines.next() {
        return Err(MeshError::parse(
            file,
            Location::Line(line),
            format!("content after the {nf} faces the header declares"),
        ));
    }
    Ok(Mesh::from_checked(vertices, faces))
}

fn short(s: &str) -> String {
    s.chars().take(24).collect()
}

/// The OFF text of `mesh` (coordinates as the shortest decimals that read back to the same f32).
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    format!(
        "OFF\n{} {} 0\n{}",
        mesh.vertices().len(),
        mesh.faces().len(),
        super::mesh::text_body(mesh)
    )
    .into_bytes()
}
