//! `swarm-bench shapes …`: point-cloud shape data.

use crate::print_out;
use clap::Subcommand;
use std::path::PathBuf;
use swarm_bench::pointcloud::{read_mesh, write_synthetic, CloudParams, Surface};

/// Point-cloud data: synthetic shape datasets and mesh files.
#[derive(Subcommand)]
pub enum ShapesCommand {
    /// Writes the eight synthetic shape classes as a ModelNet-style folder:
    /// OUT/CLASS/train/*.off and OUT/CLASS/test/*.off, every fourth file a PLY.
    Write {
        /// The folder.
        #[arg(long)]
        out: PathBuf,
        /// Training shapes per class.
        #[arg(long, default_value_t = 100)]
        train: usize,
        /// Test shapes per class.
        #[arg(long, default_value_t = 20)]
        test: usize,
        /// Seed of the shapes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Segments around the axis of the round shapes.
        #[arg(long, default_value_t = 48)]
        resolution: usize,
    },
    /// Reads mesh files (.off, .ply) and prints their vertices, faces, triangles after fan
    /// triangulation, skipped degenerate faces and surface area, one JSON object per file.
    Info {
        /// The files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

impl ShapesCommand {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        match self {
            ShapesCommand::Write { out, train, test, seed, resolution } => {
                let sampler = CloudParams { resolution, ..CloudParams::default() }.check()?;
                let n = write_synthetic(&out, &sampler, train, test, seed)?;
                eprintln!("wrote {n} mesh files to {}", out.display());
            }
            ShapesCommand::Info { files } => {
                for f in files {
                    let mesh = read_mesh(&f)?;
                    let s = Surface::new(&mesh, &f.display().to_string())?;
                    let line = serde_json::json!({
                        "file": f.display().to_string(),
                        "vertices": mesh.vertices().len(),
                        "faces": mesh.faces().len(),
                        "triangles": s.triangles(),
                        "degenerate": s.degenerate(),
                        "area": s.area(),
                    });
                    print_out(&line.to_string())?;
                }
            }
        }
        Ok(())
    }
}
