//! The Kilobot world against figures measured in the original gym-kilobots simulator:
//! free drive, turning, pushing, coasting, settling overlapping placements, staying inside the
//! arena, determinism, bad actions.

use rand::{Rng, SeedableRng};
use std::f32::consts::PI;
use swarm_bench::sim::world::{
    AgentKind, Body, ObjectShape, ObjectSpec, Pose, World, WorldConfig, WorldError, AGENT_RADIUS,
    ARENA_HALF, OVERLAP_LIMIT, SETTLE_STEPS,
};

fn one_agent(pose: Pose) -> World {
    World::new(WorldConfig::default(), &[pose], &[]).unwrap()
}

#[test]
fn full_speed_free_drive_moves_0_0092_m_per_env_step() {
    let mut w = one_agent(Pose { x: -0.2, y: 0.1, theta: 0.7 });
    for k in 1..=5 {
        w.step(&[[1.0, 0.0]]).unwrap();
        let p = w.agents()[0].pose;
        let d = ((p.x + 0.2).powi(2) + (p.y - 0.1).powi(2)).sqrt();
        assert!((d - 0.0092 * k as f32).abs() < 2e-6, "after {k} steps: {d}");
        assert!((p.theta - 0.7).abs() < 1e-6);
    }
}

#[test]
fn full_rate_turn_turns_1_4451_rad_per_env_step() {
    for dir in [1.0f32, -1.0] {
        let mut w = one_agent(Pose::default());
        // a0 = -1 is zero speed; a1 = +-1 the full turning rate
        w.step(&[[-1.0, dir]]).unwrap();
        let p = w.agents()[0].pose;
        assert!((p.theta - dir * 1.4451).abs() < 1e-4, "turned {}", p.theta);
        assert!(p.x.abs() < 1e-7 && p.y.abs() < 1e-7, "a turn on the spot does not move");
    }
}

#[test]
fn twenty_substeps_double_the_distance() {
    let cfg = WorldConfig { substeps: 20, ..WorldConfig::default() };
    let mut w = World::new(cfg, &[Pose::default()], &[]).unwrap();
    w.step(&[[1.0, 0.0]]).unwrap();
    assert!((w.agents()[0].pose.x - 0.0184).abs() < 2e-6);
}

#[test]
fn double_integrator_accelerates_to_the_speed_limit() {
    let cfg = WorldConfig { agent: AgentKind::Acceleration, ..WorldConfig::default() };
    let mut w = World::new(cfg, &[Pose::default()], &[]).unwrap();
    w.step(&[[1.0, 0.0]]).unwrap();
    // v grows by 0.005 * 0.1 per physics step: 0.0005, 0.001, ... 0.005 after 10 steps
    assert!((w.agents()[0].v - 0.005).abs() < 1e-7);
    w.step(&[[1.0, 0.0]]).unwrap();
    assert!((w.agents()[0].v - 0.01).abs() < 1e-7, "clipped at the top speed");
    w.step(&[[1.0, 0.0]]).unwrap();
    assert!((w.agents()[0].v - 0.01).abs() < 1e-7);
}

/// An agent driving head-on into a 0.1 m square pushes it: the square moves, slower than the
/// agent's free speed, and coasts to rest after the agent stops.
#[test]
fn pushing_a_square_head_on() {
    let square = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let start = -0.05 - AGENT_RADIUS - 0.005;
    let mut w = World::new(
        WorldConfig::default(),
        &[Pose { x: start, y: 0.0, theta: 0.0 }],
        &[(square, Pose::default())],
    )
    .unwrap();
    let mut pushed = Vec::new();
    for _ in 0..40 {
        let before = w.objects()[0].pose.x;
        w.step(&[[1.0, 0.0]]).unwrap();
        pushed.push(w.objects()[0].pose.x - before);
    }
    let total = w.objects()[0].pose.x;
    let late: f32 = pushed[20..].iter().sum::<f32>() / 20.0;
    println!(
        "square moved {total:.5} m in 40 env steps; {late:.5} m per env step once in contact \
        (free agent: 0.0092)"
    );
    assert!(total > 0.05, "the square is pushed: {total}");
    assert!(late > 0.0 && late < 0.0092, "slower than the free agent: {late}");
    assert!(w.objects()[0].pose.y.abs() < 1e-3, "a head-on push keeps it on the line");
    // agent stops: the square coasts on as far as in the original (5.15 mm), then rests
    let at_stop = w.objects()[0].pose.x;
    for _ in 0..30 {
        w.step(&[[-1.0, 0.0]]).unwrap();
    }
    let coast = w.objects()[0].pose.x - at_stop;
    println!("coasted {coast:.5} m after the agent stopped (original: 0.00515)");
    assert!(
        (coast - 0.00515).abs() <= 0.05 * 0.00515,
        "coasts within 5 % of the original's 5.15 mm: {coast}"
    );
    assert!(w.object_speed(0) < 1e-5, "and comes to rest: {}", w.object_speed(0));
}

fn random_world(seed: u64, n_agents: usize) -> World {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let m = ARENA_HALF - 0.02;
    let agents: Vec<Pose> = (0..n_agents)
        .map(|_| Pose {
            x: r.random_range(-m..m),
            y: r.random_range(-m..m),
            theta: r.random_range(-PI..PI),
        })
        .collect();
    let square = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let objects: Vec<(ObjectSpec, Pose)> = (0..4)
        .map(|_| {
            (
                square,
                Pose {
                    x: r.random_range(-0.35..0.35),
                    y: r.random_range(-0.35..0.35),
                    theta: r.random_range(-PI..PI),
                },
            )
        })
        .collect();
    World::new(WorldConfig::default(), &agents, &objects).unwrap()
}

#[test]
fn nobody_leaves_the_arena_in_long_random_runs() {
    let mut w = random_world(3, 50);
    let mut r = rand::rngs::StdRng::seed_from_u64(4);
    for _ in 0..600 {
        let actions: Vec<[f32; 2]> =
            (0..50).map(|_| [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)]).collect();
        w.step(&actions).unwrap();
        for a in w.agents() {
            assert!(
                a.pose.x.abs() < ARENA_HALF && a.pose.y.abs() < ARENA_HALF,
                "agent left: {:?}",
                a.pose
            );
        }
        for o in w.objects() {
            assert!(
                o.pose.x.abs() < ARENA_HALF && o.pose.y.abs() < ARENA_HALF,
                "object left: {:?}",
                o.pose
            );
        }
    }
}

#[test]
fn same_actions_give_bit_identical_trajectories() {
    let run = || {
        let mut w = random_world(9, 10);
        let mut r = rand::rngs::StdRng::seed_from_u64(10);
        let mut trace = Vec::new();
        for _ in 0..100 {
            let actions: Vec<[f32; 2]> =
                (0..10).map(|_| [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)]).collect();
            w.step(&actions).unwrap();
            trace.extend(
                w.agents()
                    .iter()
                    .map(|a| (a.pose.x.to_bits(), a.pose.y.to_bits(), a.pose.theta.to_bits())),
            );
            trace.extend(
                w.objects()
                    .iter()
                    .map(|o| (o.pose.x.to_bits(), o.pose.y.to_bits(), o.pose.theta.to_bits())),
            );
        }
        trace
    };
    assert!(run() == run());
}

#[test]
fn bad_actions_and_settings_are_rejected() {
    let mut w = one_agent(Pose::default());
    assert!(matches!(
        w.step(&[[f32::NAN, 0.0]]),
        Err(WorldError::NonFiniteAction { agent: 0, .. })
    ));
    let e = w.step(&[[0.0, f32::INFINITY]]).unwrap_err().to_string();
    assert!(e.contains("action of agent 0 is not finite"), "{e}");
    let e = w.step(&[]).unwrap_err().to_string();
    assert!(e.contains("0 actions for 1 agents"), "{e}");
    assert_eq!(w.agents()[0].pose, Pose::default(), "rejected steps change nothing");
    let e = World::new(WorldConfig { substeps: 0, ..WorldConfig::default() }, &[], &[])
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("invalid world setting substeps = 0"), "{e}");
}

#[test]
fn every_shape_is_centred_on_its_centroid_with_the_original_densities() {
    let shapes = [
        ObjectShape::Rect { w: 0.1, h: 0.1 },
        ObjectShape::Rect { w: 0.12, h: 0.05 },
        ObjectShape::Circle { r: 0.05 },
        ObjectShape::Triangle { w: 0.1, h: 0.08 },
        ObjectShape::L { w: 0.1, h: 0.15 },
        ObjectShape::T { w: 0.12, h: 0.09 },
        ObjectShape::C { w: 0.08, h: 0.12 },
    ];
    let areas = [
        0.01,
        0.006,
        PI * 0.0025,
        0.004,
        0.1 * 0.15 * (0.5 + 0.5 / 3.0),
        0.12 * 0.09 * (1.0 / 3.0 + 2.0 / 9.0),
        0.08 * 0.12 * (1.0 / 3.0 + 2.0 * (2.0 / 3.0) / 4.0),
    ];
    let objects: Vec<(ObjectSpec, Pose)> = shapes
        .iter()
        .enumerate()
        .map(|(i, &shape)| {
            (ObjectSpec { shape, kind: 0 }, Pose { x: -0.4 + 0.12 * i as f32, y: 0.0, theta: 0.0 })
        })
        .collect();
    let w = World::new(WorldConfig::default(), &[Pose { x: 0.0, y: 0.4, theta: 0.0 }], &objects)
        .unwrap();
    let kilobot_area = PI * AGENT_RADIUS * AGENT_RADIUS;
    for (k, (shape, area)) in shapes.iter().zip(areas).enumerate() {
        let (cx, cy) = w.object_center_of_mass_offset(k);
        assert!(cx.abs() < 1e-6 && cy.abs() < 1e-6, "{shape:?}: centre of mass at ({cx}, {cy})");
        let ratio = w.object_mass(k) / w.agent_mass(0);
        assert!(
            (ratio - area / kilobot_area).abs() < 1e-3 * ratio,
            "{shape:?}: mass ratio {ratio}, area ratio {}",
            area / kilobot_area
        );
        assert!(
            shape.contains(0.0, 0.0) || matches!(shape, ObjectShape::C { .. }),
            "{shape:?} covers its centroid"
        );
    }
    // the 0.1 m square is about 11.7 times as heavy as a kilobot (as in the original)
    assert!((w.object_mass(0) / w.agent_mass(0) - 11.69).abs() < 0.01);
}

/// The original's reset step separated two 0.1 m squares placed 3 cm into each other by
/// 1.55 cm each, leaving them at rest; so does the settle stage, before the first observation.
#[test]
fn overlapping_placements_are_separated_at_rest_before_the_first_observation() {
    let sq = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let w = World::new(
        WorldConfig::default(),
        &[],
        &[
            (sq, Pose { x: -0.035, y: 0.0, theta: 0.0 }),
            (sq, Pose { x: 0.035, y: 0.0, theta: 0.0 }),
        ],
    )
    .unwrap();
    let (a, b) = (w.objects()[0].pose, w.objects()[1].pose);
    let moved = [-0.035 - a.x, b.x - 0.035];
    println!(
        "settled in {} steps; each square moved {moved:?} m (original: 0.0155)",
        w.settle_steps()
    );
    for m in moved {
        assert!((m - 0.0155).abs() <= 0.002, "within 2 mm of the original's 1.55 cm: {m}");
    }
    assert!(
        a.y.abs() < 1e-4 && b.y.abs() < 1e-4 && a.theta.abs() < 1e-4 && b.theta.abs() < 1e-4,
        "pushed straight apart: {a:?} {b:?}"
    );
    assert_eq!(
        (w.object_speed(0), w.object_speed(1)),
        (0.0, 0.0),
        "at rest, no momentum from the push"
    );
    assert!(w.deepest_overlap().is_none());
    // and the first env step moves nothing that nobody pushed
    let mut w = w;
    w.step(&[]).unwrap();
    let drift = [(w.objects()[0].pose.x - a.x).abs(), (w.objects()[1].pose.x - b.x).abs()];
    println!("first env step moved them {drift:?} m");
    assert!(drift.iter().all(|&d| d < 1e-4), "{drift:?}");
}

/// Placements without overlaps take no settle steps and are kept exactly.
#[test]
fn placements_without_overlaps_are_kept() {
    let sq = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let agent = Pose { x: 0.3, y: -0.2, theta: 1.0 };
    let object = Pose { x: -0.1, y: 0.1, theta: 0.3 };
    let w = World::new(WorldConfig::default(), &[agent], &[(sq, object)]).unwrap();
    assert_eq!(w.settle_steps(), 0);
    for (got, placed) in [(w.agents()[0].pose, agent), (w.objects()[0].pose, object)] {
        // exact up to the f32 round trip of an angle through rapier's rotation
        assert!(
            got.x == placed.x && got.y == placed.y && (got.theta - placed.theta).abs() < 1e-6,
            "{got:?} vs {placed:?}"
        );
    }
}

/// A placement that cannot come apart (a bar longer than the arena is wide) is an error naming
/// the bodies, not a world that starts inside a wall.
#[test]
fn a_placement_that_cannot_be_separated_is_an_error() {
    let bar = ObjectSpec { shape: ObjectShape::Rect { w: 1.2, h: 0.05 }, kind: 0 };
    let err =
        World::new(WorldConfig::default(), &[], &[(bar, Pose::default())]).err().expect("refused");
    match err {
        WorldError::Overlap { a, b, depth, steps } => {
            assert!(a == Body::Wall || b == Body::Wall, "{a} / {b}");
            assert!(a == Body::Object(0) || b == Body::Object(0), "{a} / {b}");
            assert!(depth > OVERLAP_LIMIT);
            assert_eq!(steps, SETTLE_STEPS);
        }
        other => panic!("expected an overlap error, got {other:?}"),
    }
    let msg = World::new(WorldConfig::default(), &[], &[(bar, Pose::default())])
        .err()
        .unwrap()
        .to_string();
    assert!(
        msg.contains("object 0") && msg.contains("wall") && msg.contains("does not fit"),
        "{msg}"
    );
}

#[test]
fn overlapping_placements_are_pushed_apart() {
    // the original placed objects without an overlap check and let the engine separate them
    let sq = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let mut w = World::new(
        WorldConfig::default(),
        &[],
        &[(sq, Pose { x: 0.0, y: 0.0, theta: 0.0 }), (sq, Pose { x: 0.05, y: 0.01, theta: 0.0 })],
    )
    .unwrap();
    for _ in 0..10 {
        w.step(&[]).unwrap();
    }
    let (a, b) = (w.objects()[0].pose, w.objects()[1].pose);
    let gap = (b.x - a.x).abs().max((b.y - a.y).abs());
    assert!(gap > 0.095, "still overlapping after 10 env steps: centres {gap} apart");
}
