//! Scenario files, episodes and the vectorised env.

use rand::{Rng, SeedableRng};
use swarm_bench::sim::env::{Env, VecEnv};
use swarm_bench::sim::scenario::Scenario;

const BASE: &str = r#"
task = "assemble"
episode_length = 5
seed = 3
[agents]
count = 10
[[objects]]
shape = "square"
size = 0.1
count = 4
"#;

#[test]
fn bad_files_name_the_field_and_the_allowed_values() {
    let cases = [
        (BASE.replace("size = 0.1", "sise = 0.1"), "unknown field `sise`"),
        (
            BASE.replace("\"square\"", "\"hexagon\""),
            "unknown variant `hexagon`, expected one of `square`, `rect`, `circle`",
        ),
        (BASE.replace("\"assemble\"", "\"dance\""), "unknown variant `dance`"),
        (
            BASE.replace("count = 10", "count = 10\nkind = \"teleport\""),
            "unknown variant `teleport`, expected `velocity` or `acceleration`",
        ),
        (BASE.replace("count = 10", "count = [8, 5]"), "agents.count = [8, 5]"),
        (BASE.replace("count = 10", "count = 0"), "agents.count = 0: must be >= 1"),
        (
            BASE.replace("size = 0.1", "size = 3.0"),
            "objects[0].size = 3: must be in [0.005, 1) metres",
        ),
        (BASE.replace("episode_length = 5", "episode_length = 0"), "episode_length = 0"),
        (
            BASE.replace("count = 4", "count = 4\nposes = [[0.0, 0.0, 0.0]]"),
            "objects[0].poses = 1 poses",
        ),
    ];
    for (text, want) in cases {
        let e = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
    }
}

#[test]
fn episodes_reset_at_their_length_and_draw_new_counts() {
    let text = BASE.replace("count = 10", "count = [2, 12]");
    let s = Scenario::from_toml(&text).unwrap();
    let mut env = Env::new(&s, 1).unwrap();
    let mut counts = std::collections::BTreeSet::new();
    for step in 1..=60 {
        counts.insert(env.world().agents().len());
        let n = env.world().agents().len();
        let out = env.step(&vec![[0.5, 0.1]; n]).unwrap();
        assert_eq!(out.truncated, step % 5 == 0, "step {step}");
        assert_eq!(env.time(), step % 5);
    }
    assert_eq!(env.episode(), 12);
    assert!(counts.len() >= 4, "agent counts drawn per episode: {counts:?}");
    assert!(counts.iter().all(|&c| (2..=12).contains(&c)));
}

#[test]
fn explicit_poses_are_used() {
    let text = BASE.replace("count = 10", "count = 1\nposes = [[0.1, -0.2, 1.0]]");
    let env = Env::new(&Scenario::from_toml(&text).unwrap(), 0).unwrap();
    let p = env.world().agents()[0].pose;
    assert!((p.x - 0.1).abs() < 1e-6 && (p.y + 0.2).abs() < 1e-6 && (p.theta - 1.0).abs() < 1e-6);
}

#[test]
fn vectorised_results_do_not_depend_on_the_thread_count() {
    let s = Scenario::from_toml(BASE).unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut v = VecEnv::new(&s, 6, 11).unwrap();
            let mut trace = Vec::new();
            for t in 0..30 {
                let actions: Vec<Vec<[f32; 2]>> = (0..6)
                    .map(|e| {
                        (0..10)
                            .map(|a| {
                                [
                                    ((t * 7 + e * 3 + a) as f32 * 0.37).sin(),
                                    ((t + a) as f32 * 0.91).cos(),
                                ]
                            })
                            .collect()
                    })
                    .collect();
                for (e, o) in v.step(&actions).unwrap().into_iter().enumerate() {
                    trace.push((e, o.reward.to_bits(), o.truncated));
                }
                for env in v.envs() {
                    trace.extend(
                        env.world().agents().iter().map(|a| (t, a.pose.x.to_bits(), false)),
                    );
                }
            }
            trace
        })
    };
    let one = run(1);
    assert!(one == run(2) && one == run(3));
    // different envs got different placements
    let v = VecEnv::new(&s, 2, 11).unwrap();
    assert_ne!(v.envs()[0].world().agents()[0].pose, v.envs()[1].world().agents()[0].pose);
}

#[test]
fn a_restored_snapshot_continues_bit_for_bit() {
    let s = Scenario::from_toml(
        "task = \"assemble\"\nepisode_length = 30\n[agents]\ncount = 6\n[[objects]]\nshape = \
            \"square\"\nsize = 0.1\ncount = 3\n",
    )
    .unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let actions: Vec<Vec<[f32; 2]>> = (0..80)
        .map(|_| {
            (0..6).map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]).collect()
        })
        .collect();
    let mut a = swarm_bench::sim::env::Env::new(&s, 9).unwrap();
    for act in &actions[..45] {
        a.step(act).unwrap();
    }
    let snap = a.snapshot().unwrap();
    let mut b = swarm_bench::sim::env::Env::new(&s, 123).unwrap();
    b.restore(&snap).unwrap();
    for act in &actions[45..] {
        let (ra, rb) = (a.step(act).unwrap(), b.step(act).unwrap());
        assert_eq!(ra.reward.to_bits(), rb.reward.to_bits());
        assert_eq!(a.world().agents(), b.world().agents());
        assert_eq!(a.world().objects(), b.world().objects());
    }
    assert_eq!((a.episode(), a.time()), (b.episode(), b.time()));
    // another scenario's snapshot is refused
    let other = Scenario::from_toml("task = \"push\"\n[agents]\ncount = 2\n").unwrap();
    assert!(swarm_bench::sim::env::Env::new(&other, 1).unwrap().restore(&snap).is_err());
}

/// The reset settles overlapping placements (14 of these 20 need it) without
/// momentum: with zero actions the first env step's push reward averages at most 0.005 over 20
/// seeded placements of the reference scenario (the original: 0.003; without the settle
/// stage, 0.037).
#[test]
fn the_first_push_reward_after_a_reset_is_what_the_agents_caused() {
    let s = Scenario::from_toml(include_str!("../configs/reference.toml")).unwrap();
    let (mut total, mut settled) = (0.0, 0);
    for seed in 0..20 {
        let mut env = Env::new(&s, seed).unwrap();
        settled += usize::from(env.world().settle_steps() > 0);
        assert!(env.world().deepest_overlap().is_none(), "seed {seed}");
        total += env.step(&[[0.0, 0.0]; 10]).unwrap().reward;
    }
    let mean = total / 20.0;
    println!(
        "first push reward with zero actions: {mean:.5} on average; {settled} of 20 \
        placements needed settling"
    );
    assert!(settled > 0, "the case is exercised");
    assert!(mean <= 0.005, "{mean}");
}

/// Squares pressed together by a third can rest a few tenths of a millimetre deep in rapier's
/// contacts however long they settle (2 of 40,000 reference placements; this is one, which
/// stopped a training run before the limit existed): such a placement is kept after the settle
/// steps, since only overlaps deeper than `OVERLAP_LIMIT` are errors.
#[test]
fn a_placement_resting_slightly_overlapped_is_kept() {
    use swarm_bench::sim::world::{OVERLAP_LIMIT, SETTLE_STEPS};
    let s = Scenario::from_toml(include_str!("../configs/reference.toml")).unwrap();
    let env = Env::new(&s, 7251).expect("kept");
    assert_eq!(env.world().settle_steps(), SETTLE_STEPS);
    let o = env.world().deepest_overlap().expect("still a little overlapped");
    assert!(o.depth < OVERLAP_LIMIT, "{o:?}");
}

/// Every shape at the smallest size the scenario check passes (alone, and beside a 0.3 m side)
/// builds a world and steps; a triangle too thin to have a hull (it panicked in `World::new`)
/// is refused by the check.
#[test]
fn object_sizes_the_check_passes_build_and_a_thin_triangle_is_refused() {
    let min = swarm_bench::sim::scenario::MIN_OBJECT_SIZE;
    let e = Scenario::from_toml(
        &BASE.replace("shape = \"square\"\nsize = 0.1", "shape = \"triangle\"\nw = 0.1\nh = 1e-5"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("objects[0].h = 0.00001: must be in [0.005, 1) metres"), "{e}");
    for shape in ["rect", "triangle", "l", "t", "c"] {
        for (w, h) in [(min, min), (min, 0.3), (0.3, min)] {
            let text = BASE.replace(
                "shape = \"square\"\nsize = 0.1\ncount = 4",
                &format!("shape = \"{shape}\"\nw = {w}\nh = {h}\ncount = 1"),
            );
            let s = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{shape} {w} x {h}: {e}"));
            let mut env = Env::new(&s, 1).unwrap_or_else(|e| panic!("{shape} {w} x {h}: {e}"));
            env.step(&[[1.0, 0.0]; 10]).unwrap();
        }
    }
    for shape in ["square", "circle"] {
        for size in [min, 0.3] {
            let text = BASE.replace(
                "shape = \"square\"\nsize = 0.1\ncount = 4",
                &format!("shape = \"{shape}\"\nsize = {size}\ncount = 1"),
            );
            Env::new(&Scenario::from_toml(&text).unwrap(), 1)
                .unwrap_or_else(|e| panic!("{shape} {size}: {e}"));
        }
    }
}

/// A snapshot whose checksum was recomputed after it was changed (a crafted or hand-edited
/// checkpoint) is restored or refused, never a panic: every byte of it flipped three ways.
#[test]
fn a_changed_snapshot_with_a_matching_checksum_is_refused_or_restored_never_a_panic() {
    let s = Scenario::from_toml(
        "task = \"assemble\"\nepisode_length = 30\n[agents]\ncount = 4\n[[objects]]\nshape = \
            \"triangle\"\nw = 0.1\nh = 0.08\ncount = 2\n",
    )
    .unwrap();
    let mut a = Env::new(&s, 5).unwrap();
    for k in 0..12 {
        a.step(&[[0.5, (k as f32 * 0.3).sin()]; 4]).unwrap();
    }
    let snap = a.snapshot().unwrap();
    let body = &snap[4..];
    let stride = body.len().div_ceil(1500).max(1);
    let mut restored = 0;
    for i in (0..body.len()).step_by(stride) {
        for flip in [0x01u8, 0x80, 0xff] {
            let mut b = body.to_vec();
            b[i] ^= flip;
            let mut crafted = crc32fast::hash(&b).to_le_bytes().to_vec();
            crafted.extend(&b);
            let outcome = std::panic::catch_unwind(|| {
                let mut env = Env::new(&s, 1).unwrap();
                if env.restore(&crafted).is_ok() {
                    let n = env.world().agents().len();
                    for _ in 0..3 {
                        let _ = env.step(&vec![[1.0, -1.0]; n]);
                    }
                    return true;
                }
                false
            });
            match outcome {
                Ok(ok) => restored += usize::from(ok),
                Err(_) => panic!("byte {i} ^ {flip:#04x}: restoring a crafted snapshot panicked"),
            }
        }
    }
    assert!(restored > 0, "some changes are still valid states (another seed or action)");
}
