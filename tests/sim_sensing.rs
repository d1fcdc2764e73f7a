//! Local sensing: the range keeps exactly the neighbours within it, the kilobot mode's rows are
//! the full rows' distances, noise and drops are seeded and survive a snapshot, bad values are
//! refused by name, and the MLP's padded layout flags its agent slots.

use rand::{Rng, SeedableRng};
use std::f32::consts::PI;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::observe::{
    agent_set, flat_padded, flat_padded_dim, object_set, ObserveConfig, Observer,
};
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::sensing::{Sensing, SensingMode};
use swarm_bench::sim::world::{AgentState, ObjectShape, ObjectSpec, ObjectState, Pose};

fn state(seed: u64, n: usize, m: usize) -> (Vec<AgentState>, Vec<ObjectState>) {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let pose = |r: &mut rand::rngs::StdRng, h: f32| Pose {
        x: r.random_range(-h..h),
        y: r.random_range(-h..h),
        theta: r.random_range(-PI..PI),
    };
    let agents =
        (0..n).map(|_| AgentState { pose: pose(&mut r, 0.45), v: 0.007, w: -0.2 }).collect();
    let spec = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let objects = (0..m).map(|_| ObjectState { pose: pose(&mut r, 0.35), spec }).collect();
    (agents, objects)
}

fn with(sensing: Sensing) -> ObserveConfig {
    ObserveConfig { sensing, ..ObserveConfig::default() }
}

fn rows(x: ndarray::ArrayView2<'_, f32>) -> Vec<Vec<f32>> {
    x.rows().into_iter().map(|r| r.to_vec()).collect()
}

#[test]
fn a_range_keeps_exactly_the_global_rows_within_it() {
    for seed in 0..10 {
        let (agents, objects) = state(seed, 12, 5);
        let global = Observer::new(ObserveConfig::default()).observe(&agents, &objects).unwrap();
        for range in [0.1f32, 0.2, 0.4] {
            let local = Observer::new(with(Sensing { range: Some(range), ..Sensing::default() }))
                .observe(&agents, &objects)
                .unwrap();
            let mut seen = 0;
            for i in 0..agents.len() {
                let keep = |x: ndarray::ArrayView2<'_, f32>| {
                    rows(x).into_iter().filter(|r| r[0] <= range).collect::<Vec<_>>()
                };
                assert_eq!(
                    rows(agent_set(&local, i)),
                    keep(agent_set(&global, i)),
                    "agents of {i}, range {range}"
                );
                assert_eq!(
                    rows(object_set(&local, i)),
                    keep(object_set(&global, i)),
                    "objects of {i}, range {range}"
                );
                seen += agent_set(&local, i).nrows();
            }
            assert_eq!(
                global.flat().unwrap(),
                local.flat().unwrap(),
                "the proprioception does not depend on the range"
            );
            if range == 0.4 {
                assert!(
                    seen > 0 && seen < 12 * 11,
                    "range 0.4 m sees some but not all of the pairs ({seen})"
                );
            }
        }
    }
}

#[test]
fn kilobot_rows_are_distances_and_its_proprioception_is_its_command() {
    let (agents, objects) = state(3, 8, 4);
    let full = Observer::new(ObserveConfig::default()).observe(&agents, &objects).unwrap();
    let cfg = with(Sensing { mode: SensingMode::Kilobot, ..Sensing::default() });
    let kb = Observer::new(cfg).observe(&agents, &objects).unwrap();
    assert_eq!((cfg.agent_dim(), cfg.object_dim(), cfg.proprio_dim()), (1, 5, 2));
    for i in 0..agents.len() {
        let distances: Vec<Vec<f32>> =
            rows(agent_set(&full, i)).into_iter().map(|r| vec![r[0]]).collect();
        assert_eq!(rows(agent_set(&kb, i)), distances);
        assert_eq!(
            rows(object_set(&kb, i)),
            rows(object_set(&full, i)),
            "objects as in the full mode"
        );
        assert_eq!(kb.flat().unwrap().row(i).to_vec(), vec![0.007, -0.2], "no world-frame pose");
    }
    // double integrators: neighbours' (v, w) follow the distance
    let cfg = ObserveConfig { velocities: true, ..cfg };
    assert_eq!(cfg.agent_dim(), 3);
    let kb = Observer::new(cfg).observe(&agents, &objects).unwrap();
    assert_eq!(agent_set(&kb, 0).row(0).to_vec()[1..], [0.007, -0.2]);
}

#[test]
fn noise_and_drops_follow_the_seed_and_change_nothing_else() {
    let (agents, objects) = state(5, 10, 4);
    let noisy =
        with(Sensing { distance_noise: 0.01, bearing_noise: 0.2, drop: 0.3, ..Sensing::default() });
    let observe = |seed: u64| Observer::seeded(noisy, seed).observe(&agents, &objects).unwrap();
    let (a, b, c) = (observe(1), observe(1), observe(2));
    assert_eq!(a.sets()[0].data(), b.sets()[0].data(), "one seed, one observation");
    assert_ne!(a.sets()[0].data(), c.sets()[0].data(), "another seed, another draw");
    let global = Observer::new(ObserveConfig::default()).observe(&agents, &objects).unwrap();
    let (kept, all) = (
        a.sets()[0].n_rows() + a.sets()[1].n_rows(),
        global.sets()[0].n_rows() + global.sets()[1].n_rows(),
    );
    assert!(
        kept < all && kept as f64 > 0.5 * all as f64,
        "about 70 % of {all} rows kept, got {kept}"
    );
    for i in 0..agents.len() {
        for r in agent_set(&a, i).rows().into_iter().chain(object_set(&a, i).rows()) {
            assert!(r[0] >= 0.0, "a noisy distance is never negative");
            assert!(
                (r[1] * r[1] + r[2] * r[2] - 1.0).abs() < 1e-5,
                "a turned bearing stays a unit vector"
            );
        }
    }
    // exact sensing draws nothing: its stream is where it started
    let mut ob = Observer::seeded(with(Sensing { range: Some(0.2), ..Sensing::default() }), 9);
    ob.observe(&agents, &objects).unwrap();
    assert_eq!(ob.stream(), Observer::seeded(ObserveConfig::default(), 9).stream());
}

const NOISY: &str = r#"
task = "assemble"
episode_length = 30
[agents]
count = 6
[[objects]]
shape = "square"
size = 0.1
count = 3
[sensing]
range = 0.3
distance_noise = 0.005
bearing_noise = 0.1
drop = 0.2
"#;

#[test]
fn a_restored_snapshot_continues_the_sensing_stream() {
    let s = Scenario::from_toml(NOISY).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let actions: Vec<Vec<[f32; 2]>> = (0..50)
        .map(|_| {
            (0..6).map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]).collect()
        })
        .collect();
    let mut a = Env::new(&s, 9).unwrap();
    for act in &actions[..20] {
        a.observe().unwrap();
        a.step(act).unwrap();
    }
    let mut b = Env::new(&s, 123).unwrap();
    b.restore(&a.snapshot().unwrap()).unwrap();
    for act in &actions[20..] {
        let (oa, ob) = (a.observe().unwrap(), b.observe().unwrap());
        for k in 0..2 {
            assert_eq!(oa.sets()[k].data(), ob.sets()[k].data());
            assert_eq!(oa.sets()[k].offsets(), ob.sets()[k].offsets());
        }
        a.step(act).unwrap();
        b.step(act).unwrap();
    }
    // two envs of different seeds sense differently
    let (mut c, mut d) = (Env::new(&s, 1).unwrap(), Env::new(&s, 2).unwrap());
    assert_ne!(c.observe().unwrap().sets()[0].offsets(), d.observe().unwrap().sets()[0].offsets());
}

#[test]
fn every_bad_sensing_value_is_refused_by_name() {
    let cases = [
        ("range = 0.0", "sensing.range = 0: must be in (0, 1.5] metres"),
        ("range = 2.0", "sensing.range = 2: must be in (0, 1.5] metres"),
        ("range = nan", "sensing.range = NaN"),
        ("distance_noise = -0.1", "sensing.distance_noise = -0.1: must be in [0, 0.1] metres"),
        ("distance_noise = 0.5", "sensing.distance_noise = 0.5"),
        ("bearing_noise = 4.0", "sensing.bearing_noise = 4: must be in [0, pi] radians"),
        ("drop = 1.0", "sensing.drop = 1: must be in [0, 1)"),
        ("drop = -0.5", "sensing.drop = -0.5"),
        ("mode = \"telepathy\"", "unknown variant `telepathy`, expected `full` or `kilobot`"),
        ("rnage = 0.1", "unknown field `rnage`"),
    ];
    for (line, want) in cases {
        let text = format!("task = \"assemble\"\n[agents]\ncount = 4\n[sensing]\n{line}\n");
        let e = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
    }
}

#[test]
fn the_default_sensing_is_not_written_and_the_original_layout_is_kept() {
    let s = Scenario::from_toml(
        "task = \"assemble\"\n[agents]\ncount = 10\n[[objects]]\nshape = \
            \"square\"\nsize = 0.1\ncount = 4\n",
    )
    .unwrap();
    assert!(s.sensing.is_global());
    assert!(!toml::to_string(&s).unwrap().contains("sensing"));
    assert_eq!(flat_padded_dim(s.observe_config().unwrap(), 10, 4), 9 * 5 + 4 * 6 + 4 + 1);
    let local = Scenario::from_toml(NOISY).unwrap();
    let back: Scenario = toml::from_str(&toml::to_string(&local).unwrap()).unwrap();
    assert_eq!(back, local, "a sensing section round-trips");
}

#[test]
fn the_padded_layout_flags_the_agents_a_partial_sensing_sees() {
    let (agents, objects) = state(7, 6, 3);
    let cfg = with(Sensing { range: Some(0.4), ..Sensing::default() });
    let sets = Observer::new(cfg).observe(&agents, &objects).unwrap();
    let flat = flat_padded(&sets, cfg, 6, 3).unwrap();
    assert_eq!(flat.ncols(), flat_padded_dim(cfg, 6, 3));
    assert_eq!(flat.ncols(), 5 * 6 + 3 * 6 + 4 + 1);
    for i in 0..6 {
        let seen = agent_set(&sets, i).nrows();
        let flags: Vec<f32> = (0..5).map(|j| flat[[i, j * 6 + 5]]).collect();
        let want: Vec<f32> = (0..5).map(|j| if j < seen { 1.0 } else { 0.0 }).collect();
        assert_eq!(flags, want, "agent {i} sees {seen}");
        assert_eq!(
            flat[[i, flat.ncols() - 1]],
            object_set(&sets, i).nrows() as f32,
            "the count of sensed objects"
        );
    }
}
