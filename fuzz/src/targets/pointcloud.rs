//! Targets of the point-cloud data: OFF and PLY mesh files (parsed, triangulated, sampled) and
//! the sampled-cloud cache files.

use crate::{Target, Verdict};
use rand::SeedableRng;
use swarm_bench::pointcloud::{cache_bytes, parse_cache};
use swarm_bench::pointcloud::{
    off, ply, CloudParams, CloudSet, Mesh, MeshError, PointCount, ShapeClass, Surface,
};

fn rejected(e: impl std::fmt::Display) -> Verdict {
    Verdict::Rejected(e.to_string())
}

/// The fixtures of tests/mesh_readers.rs, from the formats' specifications.
const OFF_FIXTURES: [&[u8]; 2] = [
    include_bytes!("../../../tests/fixtures/meshes/cube.off"),
    include_bytes!("../../../tests/fixtures/meshes/fused_header_degenerate.off"),
];
const PLY_FIXTURES: [&[u8]; 4] = [
    include_bytes!("../../../tests/fixtures/meshes/cube_spec.ply"),
    include_bytes!("../../../tests/fixtures/meshes/cube_colours_edges.ply"),
    include_bytes!("../../../tests/fixtures/meshes/triangle_le.ply"),
    include_bytes!("../../../tests/fixtures/meshes/triangle_be.ply"),
];

fn synthetic_mesh(class: ShapeClass) -> Mesh {
    let sampler = CloudParams { resolution: 6, ..CloudParams::default() }.check().expect("valid");
    sampler.synthetic_mesh(class, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3))
}

/// A parsed mesh: its indices in range, its surface sampled into finite points.
fn judge(parsed: Result<Mesh, MeshError>, name: &str) -> Verdict {
    let mesh = match parsed {
        Ok(m) => m,
        Err(e) => {
            let msg = e.to_string();
            if !msg.starts_with(name) {
                return Verdict::Wrong(format!("an error that does not name the file: {msg}"));
            }
            return rejected(msg);
        }
    };
    let n = mesh.vertices().len();
    if mesh.faces().iter().flatten().any(|&i| i as usize >= n)
        || mesh.vertices().iter().flatten().any(|c| !c.is_finite())
    {
        return Verdict::Wrong("a mesh with an index out of range or a non-finite vertex".into());
    }
    let surface = match Surface::new(&mesh, name) {
        Ok(s) => s,
        Err(e) => return rejected(e),
    };
    let sampler = CloudParams::default().check().expect("valid");
    match sampler.sample(&surface, 64, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1)) {
        Ok(points) if points.iter().all(|v| v.is_finite()) => Verdict::Accepted,
        Ok(_) => Verdict::Wrong(format!(
            "non-finite points sampled from a surface of area {}",
            surface.area()
        )),
        Err(e) => rejected(e),
    }
}

/// OFF files.
pub struct OffFile;

impl Target for OffFile {
    fn name(&self) -> &'static str {
        "off"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let mut c: Vec<Vec<u8>> = OFF_FIXTURES.iter().map(|b| b.to_vec()).collect();
        c.push(off::to_bytes(&synthetic_mesh(ShapeClass::Torus)));
        c.push(b"OFF\n99999999 99999999 0\n0 0 0\n".to_vec());
        c
    }

    fn run(&self, input: &[u8]) -> Verdict {
        judge(off::parse(input, "fuzz.off"), "fuzz.off")
    }
}

/// PLY files, text and binary.
pub struct PlyFile;

impl Target for PlyFile {
    fn name(&self) -> &'static str {
        "ply"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let mut c: Vec<Vec<u8>> = PLY_FIXTURES.iter().map(|b| b.to_vec()).collect();
        let m = synthetic_mesh(ShapeClass::Capsule);
        c.extend(
            [ply::Encoding::Ascii, ply::Encoding::LittleEndian, ply::Encoding::BigEndian]
                .map(|e| ply::to_bytes(&m, e)),
        );
        c.push(
            b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float \
            x\nproperty float y\nproperty float z\nend_header\n"
                .to_vec(),
        );
        c
    }

    fn run(&self, input: &[u8]) -> Verdict {
        judge(ply::parse(input, "fuzz.ply"), "fuzz.ply")
    }
}

/// Cache files of sampled clouds.
pub struct CloudCache;

const KEY: &str = "fuzz-key";

impl Target for CloudCache {
    fn name(&self) -> &'static str {
        "cloud-cache"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let sampler = CloudParams::default().check().expect("valid");
        let set = CloudSet::synthetic(&sampler, 1, PointCount::Range(3, 9), 2).expect("valid");
        vec![cache_bytes(&set, KEY).expect("serialises")]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        match parse_cache(input, KEY) {
            Err(e) => rejected(e),
            Ok(set) => {
                let consistent = set.clouds.len() == set.labels.len()
                    && set.labels.iter().all(|&l| l < set.classes.len())
                    && set.clouds.iter().all(|c| {
                        c.ncols() == 3 && c.nrows() > 0 && c.iter().all(|v| v.is_finite())
                    });
                if !consistent {
                    return Verdict::Wrong("a cache that reads back inconsistent".into());
                }
                match set.input(&(0..set.len()).collect::<Vec<_>>()) {
                    Ok(_) => Verdict::Accepted,
                    Err(e) if set.is_empty() => rejected(e),
                    Err(e) => {
                        Verdict::Wrong(format!("a valid cache whose clouds make no batch: {e}"))
                    }
                }
            }
        }
    }
}
