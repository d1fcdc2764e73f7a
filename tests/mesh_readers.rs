//! The OFF and PLY readers on hand-written fixtures (tests/fixtures/meshes, from the formats'
//! specifications), on our writers' output, and on malformed files: every error names the file
//! and the line or byte offset.

use std::path::{Path, PathBuf};
use swarm_bench::pointcloud::{off, parse_mesh, ply, read_mesh, Mesh, Surface};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/meshes").join(name)
}

/// (vertices, faces, triangles, degenerate, area) of a fixture.
fn summary(name: &str) -> (usize, usize, usize, usize, f64) {
    let mesh = read_mesh(&fixture(name)).unwrap_or_else(|e| panic!("{e}"));
    let s = Surface::new(&mesh, name).unwrap();
    (mesh.vertices().len(), mesh.faces().len(), s.triangles(), s.degenerate(), s.area())
}

#[test]
fn fixtures_from_the_specifications_read_with_their_counts_and_areas() {
    for (name, want) in [
        ("cube.off", (8, 6, 12, 0, 6.0)),
        ("fused_header_degenerate.off", (8, 7, 12, 1, 24.0)),
        ("cube_spec.ply", (8, 6, 12, 0, 6.0)),
        ("cube_colours_edges.ply", (8, 7, 12, 0, 6.0)),
        ("triangle_le.ply", (3, 2, 1, 1, 1.0)),
        ("triangle_be.ply", (3, 2, 1, 1, 1.0)),
    ] {
        let got = summary(name);
        assert_eq!((got.0, got.1, got.2, got.3), (want.0, want.1, want.2, want.3), "{name}");
        assert!((got.4 - want.4).abs() < 1e-9, "{name}: area {}", got.4);
    }
    // both byte orders decode to the same mesh
    assert_eq!(
        read_mesh(&fixture("triangle_le.ply")).unwrap(),
        read_mesh(&fixture("triangle_be.ply")).unwrap()
    );
    let m = read_mesh(&fixture("triangle_le.ply")).unwrap();
    assert_eq!(m.vertices(), &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]);
    assert_eq!(m.faces(), &[vec![0, 1, 2], vec![0, 0, 1]]);
}

fn sample_mesh() -> Mesh {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.5, 0.0, 0.25],
        [1.0, 1.0, -0.5],
        [0.0, 1.0, 0.125],
        [0.5, 0.5, 2.0],
    ];
    Mesh::new(v, vec![vec![0, 1, 2, 3], vec![0, 1, 4], vec![1, 2, 4], vec![2, 3, 4], vec![3, 0, 4]])
        .unwrap()
}

#[test]
fn writers_round_trip_in_every_encoding() {
    let m = sample_mesh();
    assert_eq!(off::parse(&off::to_bytes(&m), "m.off").unwrap(), m);
    for e in [ply::Encoding::Ascii, ply::Encoding::LittleEndian, ply::Encoding::BigEndian] {
        assert_eq!(ply::parse(&ply::to_bytes(&m, e), "m.ply").unwrap(), m, "{e:?}");
    }
    // a face of more than 255 vertices takes the wide list count
    let ring: Vec<[f64; 3]> = (0..300)
        .map(|i| i as f64 / 300.0 * std::f64::consts::TAU)
        .map(|a| [a.cos(), a.sin(), 0.0])
        .collect();
    let big = Mesh::new(ring, vec![(0..300).collect()]).unwrap();
    let bytes = ply::to_bytes(&big, ply::Encoding::LittleEndian);
    let back = ply::parse(&bytes, "ring.ply").unwrap();
    assert_eq!(back.faces()[0].len(), 300);
    let area = Surface::new(&back, "ring").unwrap().area();
    // a regular 300-gon inscribed in the unit circle
    assert!((area - 150.0 * (std::f64::consts::TAU / 300.0).sin()).abs() < 1e-4, "{area}");
}

fn off_err(text: &str) -> String {
    off::parse(text.as_bytes(), "bad.off").unwrap_err().to_string()
}

fn ply_err(bytes: &[u8]) -> String {
    ply::parse(bytes, "bad.ply").unwrap_err().to_string()
}

#[test]
fn malformed_off_files_name_the_file_and_line() {
    let good = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    assert!(off::parse(good.as_bytes(), "good.off").is_ok());
    let cases = [
        ("", "bad.off: line 1: empty file"),
        ("COFF\n3 1 0\n", "bad.off: line 1: expected the keyword OFF"),
        ("OFFx 1 0\n", "bad.off: line 1: expected the keyword OFF"),
        ("OFF\n3\n", "bad.off: line 2: the face count is missing"),
        ("OFF\n3 -1 0\n", "bad.off: line 2: the face count is not a number"),
        (
            "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
            "bad.off: line 2: the header declares 4 vertices and 1 faces, but only 4 lines follow",
        ),
        (
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1\n3 0 1 2\n",
            "bad.off: line 5: coordinate z of vertex 2 is missing",
        ),
        (
            "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n",
            "bad.off: line 4: vertex 1 has a non-finite coordinate",
        ),
        (
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
            "bad.off: line 6: face 0 names vertex 3, but there are 3 vertices",
        ),
        (
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n",
            "bad.off: line 6: index 3 of face 0 is missing",
        ),
        (
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n",
            "bad.off: line 7: content after the 1 faces",
        ),
        ("OFF\n99999999999 0 0\n", "bad.off: line 2: 99999999999 vertices: more than the limit"),
        (
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n70000 0 1 2\n",
            "bad.off: line 6: face 0 has 70000 vertices: more than the limit",
        ),
    ];
    for (text, want) in cases {
        let e = off_err(text);
        assert!(e.starts_with(want), "{text:?}:\n  got  {e}\n  want {want}");
    }
    let e = off::parse(b"OFF\n1 0 0\n\xff\xfe 0 0\n", "bad.off").unwrap_err().to_string();
    assert!(e.starts_with("bad.off: line 3: not text"), "{e}");
}

#[test]
fn malformed_ply_files_name_the_file_and_the_line_or_byte() {
    let le = std::fs::read(fixture("triangle_le.ply")).unwrap();
    let header_len = le.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    // truncated binary: the offset of the element that could not be read
    let e = ply_err(&le[..le.len() - 3]);
    assert!(e.starts_with("bad.ply: byte "), "{e}");
    let face1 = header_len + 3 * 20 + 17;
    assert!(e.contains(&format!("byte {face1}: face 1: the file ends inside it")), "{e}");
    // counts beyond the file are refused before anything is read
    let grown = String::from_utf8_lossy(&le[..header_len])
        .replace("element face 2", "element face 2000000");
    let mut bytes = grown.into_bytes();
    bytes.extend_from_slice(&le[header_len..]);
    let e = ply_err(&bytes);
    let grown_len = header_len + "000000".len();
    assert!(
        e.contains(&format!("byte {grown_len}: the header's element counts need at least")),
        "{e}"
    );
    // an index out of range, at the face's offset
    let mut bad = le.clone();
    let i = header_len + 3 * 20 + 4 + 8; // face 0's third index
    bad[i..i + 4].copy_from_slice(&9u32.to_le_bytes());
    let e = ply_err(&bad);
    assert!(
        e.contains(&format!(
            "byte {}: face 0 names vertex 9, but there are 3 vertices",
            header_len + 60
        )),
        "{e}"
    );
    // NaN at the vertex's offset
    let mut nan = le.clone();
    nan[header_len + 20 + 4..header_len + 20 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = ply_err(&nan);
    assert!(
        e.contains(&format!("byte {}: vertex 1 has a non-finite coordinate", header_len + 20)),
        "{e}"
    );
    let text = std::fs::read_to_string(fixture("cube_spec.ply")).unwrap();
    let cases = [
        (text.replace("format ascii 1.0", "format ascii 2.x"), "bad.ply: line 2: bad header"),
        (
            text.replace("property float z\n", ""),
            "bad.ply: line 1: the vertex element has no property z",
        ),
        (text.replace("element vertex 8", "element vertex 9"), "bad.ply: byte "),
        (text.replace("0 1 1\n", "0 1 x\n"), "bad.ply: line 13: vertex 2"),
        (
            text.replace("4 7 6 5 4", "4 7 6 5 8"),
            "bad.ply: line 20: face 1 names vertex 8, but there are 8 vertices",
        ),
        (
            text.replace("0 0 1\n", "0 0 1e999\n"),
            "bad.ply: line 12: vertex 1 has a non-finite coordinate",
        ),
        (text.replace("end_header\n", ""), "bad.ply: line "),
        (format!("{text}4 0 1 2 3\n"), "bad.ply: line 25: content after the elements"),
        (text.replace("ply\n", "plx\n"), "bad.ply: line 1: not a PLY file"),
    ];
    for (t, want) in cases {
        let e = ply_err(t.as_bytes());
        assert!(e.starts_with(want), "got  {e}\nwant {want}");
    }
}

#[test]
fn extensions_choose_the_reader_and_unknown_ones_are_refused() {
    let m = sample_mesh();
    assert_eq!(parse_mesh(&off::to_bytes(&m), Path::new("a/B.OFF")).unwrap(), m);
    assert_eq!(
        parse_mesh(&ply::to_bytes(&m, ply::Encoding::Ascii), Path::new("b.ply")).unwrap(),
        m
    );
    let e = parse_mesh(b"", Path::new("c.stl")).unwrap_err().to_string();
    assert_eq!(e, "c.stl: unknown mesh format (the readers take .off and .ply)");
    let e = read_mesh(Path::new("/nonexistent/d.off")).unwrap_err().to_string();
    assert!(e.starts_with("/nonexistent/d.off: "), "{e}");
    // a mesh of only degenerate faces has no surface
    let flat =
        Mesh::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], vec![vec![0, 1, 2]]).unwrap();
    let e = Surface::new(&flat, "line.off").unwrap_err().to_string();
    assert!(e.starts_with("line.off: whole file: no face of positive"), "{e}");
}
