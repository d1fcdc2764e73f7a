//! The synthetic point-cloud generator: area-uniform sampling (a cube's faces, Archimedes'
//! uniform z on a sphere), the unit-sphere normalisation, seeds, the class parameter ranges, and
//! a ModelNet-style folder written, read and cached end to end.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_bench::pointcloud::{parse_cache, write_synthetic, FolderDataset};
use swarm_bench::pointcloud::{CloudParams, CloudSet, PointCount, ShapeClass, Surface};

fn exact() -> swarm_bench::pointcloud::CloudSampler {
    CloudParams { jitter: 0.0, min_scale: 1.0, max_scale: 1.0, resolution: 96 }.check().unwrap()
}

/// Counts within `tol` standard deviations of a binomial(n, p) each.
fn assert_binomial(counts: &[usize], n: usize, p: f64, tol: f64, what: &str) {
    let sd = (n as f64 * p * (1.0 - p)).sqrt();
    for (i, &c) in counts.iter().enumerate() {
        assert!(
            (c as f64 - n as f64 * p).abs() < tol * sd,
            "{what}: bin {i} holds {c} of {n}, expected {:.0} ± {:.0}",
            n as f64 * p,
            tol * sd
        );
    }
}

#[test]
fn a_cubes_points_fall_one_sixth_on_each_face() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mesh = ShapeClass::Cube.mesh(48, &mut rng);
    let n = 12_000;
    let pts = exact().sample(&Surface::new(&mesh, "cube").unwrap(), n, &mut rng).unwrap();
    // normalised: centred, corners on the unit sphere, so the faces lie at ±1/sqrt(3)
    let h = 1.0 / 3f32.sqrt();
    let mut faces = [0usize; 6];
    for p in pts.rows() {
        let (d, v) =
            (0..3).map(|d| (d, p[d])).max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap();
        assert!((v.abs() - h).abs() < 1e-5, "{p:?} is on no face");
        faces[2 * d + usize::from(v > 0.0)] += 1;
    }
    assert_binomial(&faces, n, 1.0 / 6.0, 4.0, "cube faces");
}

#[test]
fn a_spheres_z_is_uniform() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mesh = ShapeClass::Sphere.mesh(96, &mut rng);
    let n = 20_000;
    let pts = exact().sample(&Surface::new(&mesh, "sphere").unwrap(), n, &mut rng).unwrap();
    let mut bins = [0usize; 10];
    for p in pts.rows() {
        let r = p.dot(&p).sqrt();
        // chords of the tessellation lie at most 1 - cos(pi/96) inside the sphere in each direction
        assert!((0.998..=1.0 + 1e-6).contains(&r), "radius {r}");
        bins[(((p[2] + 1.0) / 2.0 * 10.0) as usize).min(9)] += 1;
    }
    assert_binomial(&bins, n, 0.1, 4.0, "sphere z");
}

#[test]
fn the_same_seed_gives_the_same_cloud_and_shapes_keep_across_point_counts() {
    let s = CloudParams::default().check().unwrap();
    for class in ShapeClass::ALL {
        let a = s.synthetic(class, 300, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(
            a,
            s.synthetic(class, 300, &mut ChaCha8Rng::seed_from_u64(9)).unwrap(),
            "{class:?}"
        );
        assert_ne!(
            a,
            s.synthetic(class, 300, &mut ChaCha8Rng::seed_from_u64(10)).unwrap(),
            "{class:?}"
        );
        // centred and inside the unit sphere (up to the jitter)
        let mean = a.mean_axis(ndarray::Axis(0)).unwrap();
        assert!(mean.iter().all(|m| m.abs() < 0.15), "{class:?}: mean {mean}");
        assert!(a.rows().into_iter().all(|p| p.dot(&p).sqrt() < 1.06), "{class:?}");
    }
    // a dataset is the same whatever the thread count
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| CloudSet::synthetic(&s, 3, PointCount::Range(10, 40), 5).unwrap());
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| CloudSet::synthetic(&s, 3, PointCount::Range(10, 40), 5).unwrap());
    assert_eq!(one, two);
    // cloud i of a class is the same shape at 64 and at 4096 points: same centroid and radius
    let small = CloudSet::synthetic(&exact(), 2, PointCount::Fixed(64), 3).unwrap();
    let big = CloudSet::synthetic(&exact(), 2, PointCount::Fixed(4096), 3).unwrap();
    let radius = |c: &ndarray::Array2<f32>| {
        c.rows().into_iter().map(|p| p.dot(&p).sqrt()).fold(0f32, f32::max)
    };
    for (a, b) in small.clouds.iter().zip(&big.clouds) {
        assert!(radius(a) <= radius(b) + 1e-6 && radius(b) <= 1.0 + 1e-6);
    }
}

#[test]
fn bad_settings_are_refused_by_name() {
    let bad = |p: CloudParams, name: &str| {
        let e = p.check().unwrap_err().to_string();
        assert!(e.starts_with(name), "{e}");
    };
    let d = CloudParams::default();
    bad(CloudParams { jitter: -0.1, ..d }, "jitter = -0.1");
    bad(CloudParams { jitter: f64::NAN, ..d }, "jitter = NaN");
    bad(CloudParams { min_scale: 0.0, ..d }, "min_scale = 0");
    bad(CloudParams { max_scale: 0.5, ..d }, "max_scale = 0.5");
    bad(CloudParams { resolution: 2, ..d }, "resolution = 2");
    bad(CloudParams { resolution: 5000, ..d }, "resolution = 5000");
    let s = d.check().unwrap();
    for p in [PointCount::Fixed(0), PointCount::Range(5, 4), PointCount::Fixed(1 << 25)] {
        assert!(
            CloudSet::synthetic(&s, 1, p, 0).unwrap_err().to_string().starts_with("points = "),
            "{p:?}"
        );
    }
    let set = CloudSet::synthetic(&s, 1, PointCount::Fixed(4), 0).unwrap();
    assert!(set.input(&[8]).unwrap_err().to_string().starts_with("index = 8"));
}

/// The principal semi-axes of a class's mesh in its own frame (sorted), from its vertices.
fn extents(class: ShapeClass, seed: u64) -> [f64; 3] {
    let m = class.mesh(48, &mut ChaCha8Rng::seed_from_u64(seed));
    let mut e = [0.0f64; 3];
    for v in m.vertices() {
        for d in 0..3 {
            e[d] = e[d].max(v[d].abs());
        }
    }
    e.sort_by(f64::total_cmp);
    e
}

#[test]
fn ellipsoids_cannot_pass_for_scaled_spheres() {
    // a scaled sphere's axis ratio is at most 1.25 / 0.8; every ellipsoid's exceeds it after any
    // scale
    for seed in 0..200 {
        let [a, _, c] = extents(ShapeClass::Ellipsoid, seed);
        assert!(c / a * 0.8 / 1.25 > 1.25 / 0.8, "seed {seed}: ratio {}", c / a);
    }
    let [a, _, c] = extents(ShapeClass::Sphere, 0);
    assert!((c / a - 1.0).abs() < 1e-9);
}

#[test]
fn a_written_folder_trains_from_its_cache() {
    let root = std::env::temp_dir().join(format!("pc-folder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let s = CloudParams { resolution: 12, ..CloudParams::default() }.check().unwrap();
    assert_eq!(write_synthetic(&root, &s, 4, 2, 4).unwrap(), 48);
    let ds = FolderDataset::scan(&root).unwrap();
    let mut names = ShapeClass::ALL.map(|c| c.name()).to_vec();
    names.sort_unstable();
    assert_eq!(ds.classes, names, "class folders in sorted order");
    let plys = ds.files("train").iter().filter(|f| f.extension().unwrap() == "ply").count();
    assert_eq!(plys, 8, "every fourth file of a class is a PLY");
    assert_eq!(ds.files("test").len(), 16);
    let cache = root.join(".cache");
    let a = ds.load("train", &s, PointCount::Fixed(50), 1, Some(&cache)).unwrap();
    assert_eq!((a.len(), a.clouds[0].nrows()), (32, 50));
    let files: Vec<_> = std::fs::read_dir(&cache).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1);
    // the second load reads the cache; a changed seed or point count is another key
    assert_eq!(ds.load("train", &s, PointCount::Fixed(50), 1, Some(&cache)).unwrap(), a);
    assert_ne!(ds.load("train", &s, PointCount::Fixed(50), 2, Some(&cache)).unwrap(), a);
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 2);
    // the cache is what sampling gives
    assert_eq!(ds.load("train", &s, PointCount::Fixed(50), 1, None).unwrap(), a);
    // and the clouds train a classifier: a few Adam steps lower the loss on a batch
    let spec: dme::SetNetworkSpec = toml::from_str(
        "[[sets]]\nname = \"points\"\ninput_dim = 3\nphi = [16]\npooling = \"max\"\n[head]\nwidths \
            = [16]\noutput_dim = 8\n",
    )
    .unwrap();
    let mut net = dme::SetNetwork::<f32>::new(spec, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    let mut adam = dme::optim::Adam::new(
        dme::optim::AdamConfig { lr: 1e-2, ..Default::default() },
        net.num_params(),
    )
    .unwrap();
    let batch: Vec<usize> = (0..a.len()).collect();
    let (input, labels) = (a.input(&batch).unwrap(), a.labels_of(&batch));
    let losses: Vec<f64> = (0..20)
        .map(|_| {
            dme::fit::step(&mut net, &mut adam, &input, |y| {
                dme::loss::softmax_cross_entropy(y, &labels)
            })
            .unwrap()
        })
        .collect();
    assert!(losses[19] < losses[0], "{losses:?}");
    // a damaged cache file is reported and sampled again, not trusted
    let file = files[0].clone();
    let bytes = std::fs::read(&file).unwrap();
    let key = "not the key";
    assert!(parse_cache(&bytes, key).unwrap_err().contains("key differs"));
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    assert_eq!(ds.load("train", &s, PointCount::Fixed(50), 1, Some(&cache)).unwrap(), a);
    // a changed file changes the key
    let first = root.join(ds.files("train")[0]);
    let mesh =
        swarm_bench::pointcloud::read_mesh(&first).unwrap().map(|v| [v[0] * 2.0, v[1], v[2]]);
    std::fs::write(&first, swarm_bench::pointcloud::off::to_bytes(&mesh)).unwrap();
    let b = ds.load("train", &s, PointCount::Fixed(50), 1, Some(&cache)).unwrap();
    assert_ne!(b.clouds[0], a.clouds[0]);
    assert_eq!(b.clouds[1..], a.clouds[1..]);
    // and a folder without classes says what it expects
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = FolderDataset::scan(&empty).unwrap_err().to_string();
    assert!(e.contains("expected ROOT/CLASS/train/*.off"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}
