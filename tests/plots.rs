//! What the experiment figures draw: axis ticks people read (100k, 1.6M) and spreads over
//! seeds that stay inside the quantity's range.

use swarm_bench::viz::plot::{count_tick, BandPoint, MIN_SEEDS_FOR_STD};

#[test]
fn count_ticks_read_as_people_write_counts() {
    let ticks: Vec<String> =
        [0.0, 950.0, 1000.0, 100_000.0, 819_200.0, 1_600_000.0, 16_384_000.0, 2.5e9]
            .map(count_tick)
            .into();
    assert_eq!(ticks, ["0", "950", "1k", "100k", "819.2k", "1.6M", "16.4M", "2.5G"]);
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
