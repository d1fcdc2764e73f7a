//! What the experiment figures draw: axis ticks people read (100k, 1.6M) and spreads over
//! seeds that stay inside the quantity's range.

use swarm_bench::viz::plot::{count_tick, iteration_tick, plot_runs, BandPoint, MIN_SEEDS_FOR_STD};

#[test]
fn count_ticks_read_as_people_write_counts() {
    let ticks: Vec<String> =
        [0.0, 950.0, 1000.0, 100_000.0, 819_200.0, 1_600_000.0, 16_384_000.0, 2.5e9]
            .map(count_tick)
            .into();
    assert_eq!(ticks, ["0", "950", "1k", "100k", "819.2k", "1.6M", "16.4M", "2.5G"]);
}

#[test]
fn iteration_ticks_are_whole_iterations() {
    let ticks: Vec<String> = [0.0, 0.2, 1.0, 1.5, 5.0, 80.0].iter().map(iteration_tick).collect();
    assert_eq!(ticks, ["0", "", "1", "", "5", "80"]);
}

/// The `y` of every point of each `<polyline>` drawn with `stroke-width` 2 (the curves and
/// their legend marks), and of each `<text>` with its content.
fn svg_parts(svg: &str) -> (Vec<Vec<f64>>, Vec<(f64, String)>) {
    let attr = |el: &str, name: &str| -> Option<String> {
        let at = el.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(el[at..].split('"').next()?.to_string())
    };
    let lines = svg
        .split("<polyline")
        .skip(1)
        .filter(|el| attr(el, "stroke-width").as_deref() == Some("2"))
        .map(|el| {
            let pts = attr(el, "points").unwrap_or_default();
            pts.split_whitespace().filter_map(|p| p.split(',').nth(1)?.parse().ok()).collect()
        })
        .collect();
    let texts = svg
        .split("<text")
        .skip(1)
        .filter_map(|el| {
            let y = attr(el, "y")?.parse().ok()?;
            let body = el.split('>').nth(1)?.split('<').next()?.trim().to_string();
            Some((y, body))
        })
        .collect();
    (lines, texts)
}

#[test]
fn a_run_curve_keeps_its_legend_above_the_curve() {
    let dir = dme_suite::fixtures::tmp("plot-legend");
    let run = dir.join("run");
    let out = std::process::Command::new(dme_suite::fixtures::swarm_bench_bin())
        .args(["train", "--quiet", "--eval-episodes", "0", "--set", "iterations=6", "--config"])
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/tiny-assembly.toml"))
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let svg_path = dir.join("curve.svg");
    // a baseline below the curve, as a random policy's distance is for a run that gets worse
    plot_runs(&[run], "final_pair_distance", Some((0.3, "random")), "t", &svg_path).unwrap();
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let (lines, texts) = svg_parts(&svg);
    // the curve has a point per iteration, the legend's marks two
    let curve = lines.iter().find(|l| l.len() == 6).expect("the curve");
    let top = curve.iter().copied().fold(f64::MAX, f64::min);
    let legend = texts.iter().find(|(_, s)| s == "run").expect("the legend's entry").0;
    // SVG y grows downwards: the legend's last line ends above the curve's highest point
    let random = texts.iter().find(|(_, s)| s == "random").expect("the baseline's entry").0;
    assert!(legend.max(random) + 12.0 < top, "legend at {legend}-{random}, curve top {top}");
    let iteration_labels: Vec<&str> =
        texts.iter().map(|(_, s)| s.as_str()).filter(|s| s.contains('.')).collect();
    assert!(!iteration_labels.contains(&"1.0"), "{iteration_labels:?}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bands_show_the_range_under_five_seeds_and_two_std_from_five_cut_at_the_floor() {
    assert_eq!(MIN_SEEDS_FOR_STD, 5);
    let three = BandPoint::of(4, 100, &[0.1, 0.3, 0.2], 0.0).unwrap();
    assert_eq!((three.iteration, three.env_steps, three.seeds), (4, 100, 3));
    assert!((three.mean - 0.2).abs() < 1e-12 && three.low == 0.1 && three.high == 0.3);
    // five seeds: mean ± 2 sample standard deviations
    let five = BandPoint::of(1, 1, &[1.0, 2.0, 3.0, 4.0, 5.0], f64::NEG_INFINITY).unwrap();
    let sd = 2.5f64.sqrt();
    assert!(
        (five.low - (3.0 - 2.0 * sd)).abs() < 1e-12 && (five.high - (3.0 + 2.0 * sd)).abs() < 1e-12
    );
    // a distance's band never goes below 0
    let wide = BandPoint::of(1, 1, &[0.01, 0.02, 0.3, 0.01, 0.02], 0.0).unwrap();
    assert_eq!(wide.low, 0.0);
    assert!(wide.high > wide.mean);
    assert!(BandPoint::of(1, 1, &[], 0.0).is_none());
}
