//! Point-cloud classification with M-embeddings: a feature network phi applied to every point,
//! a pooling over the cloud (mean, max, softmax with a learned temperature per feature, or
//! mean and max concatenated), a head MLP, softmax cross-entropy and Adam (PointNet without its
//! alignment networks, in the terms of Gebhardt et al., "Using M-Embeddings to Learn Control
//! Strategies for Robot Swarms", Swarm Intelligence 2020).
//!
//!     cargo run --release --example point_cloud -- --quick         # < 2 minutes on 2 cores
//!     cargo run --release --example point_cloud                    # 5 seeds, the full table
//!     cargo run --release --example point_cloud -- --data DIR      # a ModelNet-style folder
//!     cargo run --release --example point_cloud -- --classify shape.off
//!
//! Every pooling is trained on clouds of 256 points and once more on clouds of 64 to 512
//! points (ragged batches), then tested on the same test shapes sampled at 32 to 4,096 points.
//! Prints the accuracy table (mean ± sample std over seeds) and a confusion matrix; writes
//! `results.json`, `accuracy.svg` (accuracy against point count), `beta.svg` (the learned
//! temperatures) and `model.safetensors` (the softmax model of the first seed) to `--out`.

use clap::Parser;
use dme::optim::{Adam, AdamConfig};
use dme::{fit, loss, SetNetwork, SetNetworkSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use swarm_bench::pointcloud::{
    CloudParams, CloudSampler, CloudSet, FolderDataset, PointCount, SET_NAME,
};
use swarm_bench::rl::stats::mean_std;
use swarm_bench::viz::chart::{plot_histogram, plot_lines_log_x, Line, YAxis};

/// Every setting of the experiment; a TOML file given by `--config` overrides any of them.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// Training clouds per class (synthetic data).
    train_per_class: usize,
    /// Test clouds per class (synthetic data).
    test_per_class: usize,
    /// Points per training cloud of the fixed-size training.
    train_points: usize,
    /// Bounds of the point count per cloud of the ragged training.
    ragged_points: [usize; 2],
    /// Point counts of the test clouds.
    test_points: Vec<usize>,
    /// Adam steps per training.
    steps: usize,
    /// Clouds per minibatch.
    batch: usize,
    /// Adam's step size at the start; it decays to 0 on a cosine over the steps.
    lr: f64,
    /// Hidden widths of phi (the last is the embedding's width).
    phi: Vec<usize>,
    /// Hidden widths of the head.
    head: Vec<usize>,
    /// The poolings compared (a list is concatenated).
    poolings: Vec<Vec<String>>,
    /// Training seeds 1..=seeds (initialisation, minibatch order and training shapes).
    seeds: u64,
    /// Draw new training shapes for every pass over the training set (synthetic data only;
    /// a folder's meshes are sampled once).
    fresh_shapes: bool,
    /// How clouds are drawn from surfaces.
    cloud: CloudParams,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            train_per_class: 250,
            test_per_class: 100,
            train_points: 256,
            ragged_points: [64, 512],
            test_points: vec![32, 64, 256, 1024, 4096],
            steps: 6000,
            batch: 32,
            lr: 3e-3,
            phi: vec![64, 128],
            head: vec![64],
            poolings: [&["mean"][..], &["max"], &["softmax"], &["mean", "max"]]
                .iter()
                .map(|p| p.iter().map(|s| s.to_string()).collect())
                .collect(),
            seeds: 5,
            fresh_shapes: true,
            cloud: CloudParams::default(),
        }
    }
}

impl Config {
    fn quick() -> Self {
        Config {
            test_per_class: 25,
            test_points: vec![32, 256, 1024],
            steps: 1000,
            seeds: 1,
            ..Config::default()
        }
    }
}

#[derive(Parser)]
#[command(about = "Point-cloud classification with M-embeddings")]
struct Args {
    /// A small run (one seed, fewer steps): under 2 minutes on 2 cores.
    #[arg(long)]
    quick: bool,
    /// Settings (TOML; keys as in the Config struct) over the defaults (or --quick's).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Train and test on a ModelNet-style folder (CLASS/train/*.off|ply, CLASS/test/...)
    /// instead of the synthetic shapes.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Where the folder's sampled clouds are cached (default: DATA/.cache).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "target/point-cloud")]
    out: PathBuf,
    /// Classify this mesh (.off, .ply) or point file (a .ply of vertices only) with a saved
    /// model instead of training.
    #[arg(long)]
    classify: Option<PathBuf>,
    /// The model --classify uses.
    #[arg(long, default_value = "target/point-cloud/model.safetensors")]
    model: PathBuf,
    /// Print the table and redraw the plots from the results.json in --out, without training.
    #[arg(long)]
    replot: bool,
    /// Points sampled from the mesh that --classify reads.
    #[arg(long, default_value_t = 1024)]
    points: usize,
}

type Error = Box<dyn std::error::Error>;
/// Mean test accuracy by (pooling, training point counts, test point count).
type MeanAccuracy = HashMap<(String, String, usize), f64>;
/// The training set of each pass over it.
type TrainingSets<'a> = &'a dyn Fn(u64) -> Result<CloudSet, Error>;

fn spec(c: &Config, pooling: &[String], classes: usize) -> Result<SetNetworkSpec, Error> {
    let list = |v: &[usize]| v.iter().map(|w| w.to_string()).collect::<Vec<_>>().join(", ");
    let pooling = pooling.iter().map(|p| format!("\"{p}\"")).collect::<Vec<_>>().join(", ");
    let text = format!(
        "[[sets]]\nname = \"{SET_NAME}\"\ninput_dim = 3\nphi = [{}]\npooling = \
            [{pooling}]\n[head]\nwidths = [{}]\noutput_dim = {classes}\n",
        list(&c.phi),
        list(&c.head)
    );
    Ok(toml::from_str(&text)?)
}

/// Trains one network; `data(pass)` gives the training set of each pass over it. Returns the
/// network and its accuracy on the last pass's training set.
fn train(
    c: &Config,
    pooling: &[String],
    data: &dyn Fn(u64) -> Result<CloudSet, Error>,
    seed: u64,
) -> Result<(SetNetwork<f32>, f64), Error> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut set = data(0)?;
    let mut net = SetNetwork::<f32>::new(spec(c, pooling, set.classes.len())?, &mut rng)?;
    let mut adam = Adam::new(AdamConfig { lr: c.lr, ..AdamConfig::default() }, net.num_params())?;
    let (mut step, mut pass) = (0, 0);
    while step < c.steps {
        if pass > 0 && c.fresh_shapes {
            set = data(pass)?;
        }
        for batch in fit::Minibatches::shuffled(set.len(), c.batch, &mut rng)? {
            // a cosine decay of the step size
            adam.set_lr(
                c.lr * 0.5
                    * (1.0 + (std::f64::consts::PI * step as f64 / c.steps as f64).cos()).max(1e-6),
            )?;
            let labels = set.labels_of(&batch);
            fit::step(&mut net, &mut adam, &set.input(&batch)?, |y| {
                loss::softmax_cross_entropy(y, &labels)
            })?;
            step += 1;
            if step == c.steps {
                break;
            }
        }
        pass += 1;
    }
    let right = predict(&net, &set)?.iter().zip(&set.labels).filter(|(p, l)| p == l).count();
    Ok((net, right as f64 / set.len() as f64))
}

/// Predicted classes of every cloud of `data`, in chunks of at most 64 clouds.
fn predict(net: &SetNetwork<f32>, data: &CloudSet) -> Result<Vec<usize>, Error> {
    let idx: Vec<usize> = (0..data.len()).collect();
    let mut out = Vec::with_capacity(data.len());
    for chunk in idx.chunks(64) {
        let y = net.forward(&data.input(chunk)?)?;
        out.extend(y.rows().into_iter().map(|r| {
            r.iter()
                .enumerate()
                .fold((0, f32::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b })
                .0
        }));
    }
    Ok(out)
}

/// One result row: a pooling, its training point counts, a seed and the test accuracies.
#[derive(Serialize, Deserialize)]
struct Run {
    pooling: String,
    training: String,
    seed: u64,
    train_accuracy: f64,
    accuracy: Vec<(usize, f64)>,
    seconds: f64,
}

/// The training sets (by seed and pass) and the test sets (by point count).
struct Data {
    train_fixed: Box<dyn Fn(u64, u64) -> Result<CloudSet, Error>>,
    train_ragged: Box<dyn Fn(u64, u64) -> Result<CloudSet, Error>>,
    test: Vec<(usize, CloudSet)>,
}

fn synthetic(c: &Config, sampler: CloudSampler) -> Result<Data, Error> {
    let (tp, tf, [lo, hi]) = (c.train_per_class, c.train_points, c.ragged_points);
    let test = c
        .test_points
        .iter()
        .map(|&n| {
            Ok((n, CloudSet::synthetic(&sampler, c.test_per_class, PointCount::Fixed(n), 1 << 32)?))
        })
        .collect::<Result<_, Error>>()?;
    Ok(Data {
        // pass p of seed s draws its shapes from the dataset seed s + p * 2^20
        train_fixed: Box::new(move |seed, pass| {
            Ok(CloudSet::synthetic(&sampler, tp, PointCount::Fixed(tf), seed + (pass << 20))?)
        }),
        train_ragged: Box::new(move |seed, pass| {
            Ok(CloudSet::synthetic(&sampler, tp, PointCount::Range(lo, hi), seed + (pass << 20))?)
        }),
        test,
    })
}

fn folder(c: &Config, sampler: CloudSampler, root: &Path, cache: &Path) -> Result<Data, Error> {
    let ds = FolderDataset::scan(root)?;
    println!(
        "{}: {} classes, {} training and {} test files",
        root.display(),
        ds.classes.len(),
        ds.files("train").len(),
        ds.files("test").len()
    );
    let test = c
        .test_points
        .iter()
        .map(|&n| Ok((n, ds.load("test", &sampler, PointCount::Fixed(n), 1 << 32, Some(cache))?)))
        .collect::<Result<_, Error>>()?;
    let (tf, [lo, hi]) = (c.train_points, c.ragged_points);
    let (a, b) = (ds.clone(), ds);
    let cache = cache.to_path_buf();
    let cache2 = cache.clone();
    Ok(Data {
        train_fixed: Box::new(move |seed, _| {
            Ok(a.load("train", &sampler, PointCount::Fixed(tf), seed, Some(&cache))?)
        }),
        train_ragged: Box::new(move |seed, _| {
            Ok(b.load("train", &sampler, PointCount::Range(lo, hi), seed, Some(&cache2))?)
        }),
        test,
    })
}

/// At most `n` of a point file's points (drawn without replacement), centred on their mean and
/// scaled so that the farthest lies on the unit sphere.
fn point_file_cloud(
    points: &[[f64; 3]],
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Result<ndarray::Array2<f32>, Error> {
    if points.is_empty() {
        return Err("the file has neither faces nor points".into());
    }
    let chosen = rand::seq::index::sample(rng, points.len(), n.min(points.len()));
    let picked: Vec<[f64; 3]> = chosen.iter().map(|i| points[i]).collect();
    let c: [f64; 3] =
        std::array::from_fn(|d| picked.iter().map(|p| p[d]).sum::<f64>() / picked.len() as f64);
    let r = picked
        .iter()
        .map(|p| (0..3).map(|d| (p[d] - c[d]).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    Ok(ndarray::Array2::from_shape_fn((picked.len(), 3), |(i, d)| {
        ((picked[i][d] - c[d]) / r) as f32
    }))
}

fn classify(args: &Args) -> Result<(), Error> {
    let bytes = std::fs::read(&args.model)
        .map_err(|e| format!("{}: {e} (train a model first)", args.model.display()))?;
    let net = SetNetwork::<f32>::from_safetensors(&bytes)?;
    let meta = dme::params::read_metadata(&bytes)?;
    let classes: Vec<String> =
        serde_json::from_str(meta.get("classes").ok_or("the model file names no classes")?)?;
    let params: CloudParams =
        serde_json::from_str(meta.get("cloud").ok_or("the model file has no sampler settings")?)?;
    let file = args.classify.as_ref().expect("classify mode");
    let mesh = swarm_bench::pointcloud::read_mesh(file)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (cloud, what) = if mesh.faces().is_empty() {
        // a point file (a PLY of vertices only): its points, centred and scaled to the unit sphere
        (
            point_file_cloud(mesh.vertices(), args.points, &mut rng)?,
            format!("{} points", mesh.vertices().len()),
        )
    } else {
        let surface = swarm_bench::pointcloud::Surface::new(&mesh, &file.display().to_string())?;
        let what = format!(
            "{} triangles ({} degenerate skipped)",
            surface.triangles(),
            surface.degenerate()
        );
        (params.check()?.sample(&surface, args.points, &mut rng)?, what)
    };
    let cloud_len = cloud.nrows();
    let set = CloudSet { clouds: vec![cloud], labels: vec![0], classes: classes.clone() };
    let logits = net.forward(&set.input(&[0])?)?;
    let z: Vec<f64> = logits.row(0).iter().map(|&v| v as f64).collect();
    let m = z.iter().cloned().fold(f64::MIN, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    let mut ranked: Vec<(usize, f64)> = e.iter().map(|v| v / s).enumerate().collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1));
    println!("{}: {what}, {} points classified", file.display(), cloud_len);
    for (i, p) in ranked.iter().take(3) {
        println!("  {:<12} {:>6.1} %", classes[*i], 100.0 * p);
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Prints the accuracy table (pooling x training rows, test point counts as columns); returns
/// its lines for the plot and the mean accuracy by (pooling, training, point count).
fn accuracy_table(c: &Config, runs: &[Run]) -> (Vec<Line>, MeanAccuracy) {
    print!("{:<10} {:>8}", "pooling", "trained");
    for n in &c.test_points {
        print!(" {:>13}", format!("{n} pts"));
    }
    println!();
    let mut lines = Vec::new();
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in runs {
        if !keys.contains(&(r.pooling.clone(), r.training.clone())) {
            keys.push((r.pooling.clone(), r.training.clone()));
        }
    }
    let mut summary = HashMap::new();
    for (pooling, training) in &keys {
        print!("{pooling:<10} {training:>8}");
        let mut points = Vec::new();
        for (k, n) in c.test_points.iter().enumerate() {
            let v: Vec<f64> = runs
                .iter()
                .filter(|r| &r.pooling == pooling && &r.training == training)
                .map(|r| 100.0 * r.accuracy[k].1)
                .collect();
            let (m, s) = mean_std(&v).unwrap_or((f64::NAN, f64::NAN));
            print!(" {:>13}", format!("{m:.1} ± {s:.1}"));
            points.push((*n as f64, m, s));
            summary.insert((pooling.clone(), training.clone(), *n), m);
        }
        println!();
        lines.push(Line { label: format!("{pooling}, trained on {training}"), points });
    }
    (lines, summary)
}

/// Writes `accuracy.svg` and (with temperatures) `beta.svg` into `out`.
fn plots(lines: &[Line], betas: &[f64], out: &Path) -> Result<(), Error> {
    plot_lines_log_x(
        lines,
        "test points per cloud",
        "accuracy (%)",
        YAxis::Linear,
        "Shape classification: accuracy against point count",
        &out.join("accuracy.svg"),
    )?;
    if !betas.is_empty() {
        plot_histogram(
            betas,
            30,
            "learned beta",
            "Softmax pooling: learned temperatures (all seeds)",
            &out.join("beta.svg"),
        )?;
    }
    Ok(())
}

/// `--replot`: the table and the plots again from the `results.json` in `out`.
fn replot(out: &Path) -> Result<(), Error> {
    #[derive(Deserialize)]
    struct Results {
        config: Config,
        runs: Vec<Run>,
        #[serde(default)]
        betas: Vec<f64>,
    }
    let path = out.join("results.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let r: Results = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let (lines, _) = accuracy_table(&r.config, &r.runs);
    plots(&lines, &r.betas, out)?;
    println!(
        "redrew accuracy.svg{} in {}",
        if r.betas.is_empty() { "" } else { " and beta.svg" },
        out.display()
    );
    Ok(())
}

fn run(args: Args) -> Result<(), Error> {
    if args.classify.is_some() {
        return classify(&args);
    }
    if args.replot {
        return replot(&args.out);
    }
    let mut c = if args.quick { Config::quick() } else { Config::default() };
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        // keys not given keep the values chosen above
        let mut base = toml::Table::try_from(&c)?;
        base.extend(
            toml::from_str::<toml::Table>(&text).map_err(|e| format!("{}: {e}", path.display()))?,
        );
        c = base.try_into().map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if c.batch == 0 || c.seeds == 0 || c.test_points.is_empty() || c.poolings.is_empty() {
        return Err("batch, seeds, test_points and poolings must not be empty or zero".into());
    }
    let sampler = c.cloud.check()?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let t0 = Instant::now();
    let data = match &args.data {
        Some(root) => {
            folder(&c, sampler, root, &args.cache.clone().unwrap_or_else(|| root.join(".cache")))?
        }
        None => synthetic(&c, sampler)?,
    };
    let classes = data.test[0].1.classes.clone();
    println!(
        "point clouds: {} classes, {} Adam steps of {} clouds per training, {} seed(s); test \
            clouds at {:?} points (data ready in {:.1} s)",
        classes.len(),
        c.steps,
        c.batch,
        c.seeds,
        c.test_points,
        t0.elapsed().as_secs_f64()
    );
    let mut runs = Vec::new();
    let mut betas = Vec::new();
    let mut confusion = vec![vec![0usize; classes.len()]; classes.len()];
    let confusion_at = *c.test_points.iter().min_by_key(|&&n| n.abs_diff(1024)).expect("non-empty");
    for seed in 1..=c.seeds {
        for pooling in &c.poolings {
            let name = pooling.join("+");
            let fixed = |pass| (data.train_fixed)(seed, pass);
            let ragged = |pass| (data.train_ragged)(seed, pass);
            let trainings: [(String, TrainingSets); 2] = [
                (format!("{}", c.train_points), &fixed),
                (format!("{}-{}", c.ragged_points[0], c.ragged_points[1]), &ragged),
            ];
            for (training, set) in trainings {
                let t = Instant::now();
                let (net, train_accuracy) = train(&c, pooling, set, seed)?;
                let mut accuracy = Vec::new();
                for (n, test) in &data.test {
                    let pred = predict(&net, test)?;
                    let right = pred.iter().zip(&test.labels).filter(|(p, l)| p == l).count();
                    accuracy.push((*n, right as f64 / test.len() as f64));
                    if name == "softmax"
                        && training == c.train_points.to_string()
                        && *n == confusion_at
                    {
                        for (p, l) in pred.iter().zip(&test.labels) {
                            confusion[*l][*p] += 1;
                        }
                    }
                }
                if name == "softmax" && training == c.train_points.to_string() {
                    betas.extend(net.param(&format!("{SET_NAME}.beta"))?.iter().map(|&b| b as f64));
                    if seed == 1 {
                        let meta = HashMap::from([
                            ("classes".to_string(), serde_json::to_string(&classes)?),
                            ("cloud".to_string(), serde_json::to_string(&c.cloud)?),
                        ]);
                        let path = args.out.join("model.safetensors");
                        swarm_bench::store::write_atomic(
                            &path,
                            &net.to_safetensors_with_metadata(meta)?,
                        )
                        .map_err(|e| format!("{}: {e}", path.display()))?;
                    }
                }
                let line = accuracy
                    .iter()
                    .map(|(n, a)| format!("{n}: {:.1}", 100.0 * a))
                    .collect::<Vec<_>>()
                    .join(", ");
                println!(
                    "seed {seed} {name:<9} trained on {training:>7} points ({:>5.1} s): training \
                        set {:.1} %, test accuracy % at {line}",
                    t.elapsed().as_secs_f64(),
                    100.0 * train_accuracy
                );
                runs.push(Run {
                    pooling: name.clone(),
                    training,
                    seed,
                    train_accuracy,
                    accuracy,
                    seconds: t.elapsed().as_secs_f64(),
                });
            }
        }
    }
    println!(
        "\ntest accuracy (%), mean ± std over {} seed(s), {} test clouds per point count",
        c.seeds,
        data.test[0].1.len()
    );
    let (lines, summary) = accuracy_table(&c, &runs);
    println!(
        "\nconfusion matrix of softmax pooling (trained on {} points) at {confusion_at} test \
            points, summed over seeds (rows: true class)",
        c.train_points
    );
    print!("{:<10}", "");
    for name in &classes {
        print!(" {:>6}", &name[..name.len().min(6)]);
    }
    println!();
    for (i, row) in confusion.iter().enumerate() {
        print!("{:<10}", classes[i]);
        for v in row {
            print!(" {v:>6}");
        }
        println!();
    }
    plots(&lines, &betas, &args.out)?;
    let json = serde_json::json!({ "config": c, "runs": runs, "betas": betas });
    swarm_bench::store::write_atomic(
        &args.out.join("results.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    println!(
        "wrote results.json, accuracy.svg, beta.svg and model.safetensors to {} ({:.0} s in all)",
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    // the expectation of the full run: max and softmax at least 90 % at 256 points, at most 5
    // points lower at 1024
    if c.steps < Config::default().steps {
        println!(
            "(a short run: the full run's expectation, at least 90 % for max and softmax \
            pooling at 256 points, is for 6,000 steps)"
        );
        return Ok(());
    }
    let fixed = c.train_points.to_string();
    for p in ["max", "softmax"] {
        if let (Some(a), Some(b)) = (
            summary.get(&(p.to_string(), fixed.clone(), 256)),
            summary.get(&(p.to_string(), fixed.clone(), 1024)),
        ) {
            let ok = *a >= 90.0 && *b >= a - 5.0;
            println!(
                "{}: {p} pooling {a:.1} % at 256 points, {b:.1} % at 1024 (goal: at least 90 %, at \
                    most 5 points lower)",
                if ok { "PASS" } else { "MISS" }
            );
        }
    }
    Ok(())
}
