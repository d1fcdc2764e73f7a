//! Observations: hand-computed values, invariance under moving the whole world, relabelling.

use rand::{Rng, SeedableRng};
use std::f32::consts::{FRAC_PI_2, PI};
use swarm_bench::sim::observe::{agent_set, object_set, ObserveConfig, Observer};
use swarm_bench::sim::world::{AgentState, ObjectShape, ObjectSpec, ObjectState, Pose};

fn agent(x: f32, y: f32, theta: f32) -> AgentState {
    AgentState { pose: Pose { x, y, theta }, v: 0.004, w: -0.3 }
}

fn object(x: f32, y: f32, theta: f32, kind: u8) -> ObjectState {
    ObjectState {
        pose: Pose { x, y, theta },
        spec: ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind },
    }
}

fn close(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn hand_computed_rows() {
    let agents = [agent(0.0, 0.0, FRAC_PI_2), agent(0.0, 0.1, FRAC_PI_2)];
    let objects = [object(0.1, 0.0, 0.0, 1)];
    let cfg = ObserveConfig { velocities: true, object_types: true, ..ObserveConfig::default() };
    let obs = Observer::new(cfg).observe(&agents, &objects).unwrap();
    // agent 0 faces +y: agent 1 is 0.1 m straight ahead with the same heading
    assert!(close(
        agent_set(&obs, 0).row(0).as_slice().unwrap(),
        &[0.1, 0.0, 1.0, 0.0, 1.0, 0.004, -0.3]
    ));
    // agent 1 sees agent 0 straight behind
    assert!(close(
        agent_set(&obs, 1).row(0).as_slice().unwrap(),
        &[0.1, 0.0, -1.0, 0.0, 1.0, 0.004, -0.3]
    ));
    // the object is 0.1 m to agent 0's right (bearing -pi/2), turned -pi/2 relative to it, type 1
    assert!(close(
        object_set(&obs, 0).row(0).as_slice().unwrap(),
        &[0.1, -1.0, 0.0, -1.0, 0.0, 0.0, 1.0]
    ));
    // proprioception in world coordinates
    assert!(close(
        obs.flat().unwrap().row(1).as_slice().unwrap(),
        &[0.0, 0.1, 1.0, 0.0, 0.004, -0.3]
    ));
}

fn random_state(seed: u64, n: usize, m: usize) -> (Vec<AgentState>, Vec<ObjectState>) {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let agents = (0..n)
        .map(|_| {
            agent(r.random_range(-0.45..0.45), r.random_range(-0.45..0.45), r.random_range(-PI..PI))
        })
        .collect();
    let objects = (0..m)
        .map(|k| {
            object(
                r.random_range(-0.35..0.35),
                r.random_range(-0.35..0.35),
                r.random_range(-PI..PI),
                k as u8 % 2,
            )
        })
        .collect();
    (agents, objects)
}

#[test]
fn moving_the_whole_world_leaves_the_sets_unchanged() {
    let cfg = ObserveConfig { velocities: false, object_types: true, ..ObserveConfig::default() };
    for seed in 0..20 {
        let (agents, objects) = random_state(seed, 10, 4);
        let (phi, tx, ty) = (0.3 + seed as f32, 0.2, -0.1);
        let (c, s) = (phi.cos(), phi.sin());
        let mv = |p: Pose| Pose {
            x: c * p.x - s * p.y + tx,
            y: s * p.x + c * p.y + ty,
            theta: p.theta + phi,
        };
        let agents2: Vec<AgentState> =
            agents.iter().map(|a| AgentState { pose: mv(a.pose), ..*a }).collect();
        let objects2: Vec<ObjectState> =
            objects.iter().map(|o| ObjectState { pose: mv(o.pose), ..*o }).collect();
        let mut ob = Observer::new(cfg);
        let a = ob.observe(&agents, &objects).unwrap();
        let b = ob.observe(&agents2, &objects2).unwrap();
        for k in 0..2 {
            let (x, y) = (a.sets()[k].data(), b.sets()[k].data());
            assert!(x.iter().zip(y.iter()).all(|(p, q)| (p - q).abs() < 1e-5), "set {k} changed");
        }
        // proprioception is in world coordinates: it moves with the world
        assert!(!close(
            a.flat().unwrap().as_slice().unwrap(),
            b.flat().unwrap().as_slice().unwrap()
        ));
    }
}

fn sorted_rows(m: ndarray::ArrayView2<f32>) -> Vec<Vec<f32>> {
    let mut rows: Vec<Vec<f32>> = m.rows().into_iter().map(|r| r.to_vec()).collect();
    rows.sort_by(|a, b| a.partial_cmp(b).unwrap());
    rows
}

#[test]
fn relabelling_agents_only_permutes_the_sets() {
    let cfg = ObserveConfig::default();
    let (agents, objects) = random_state(7, 8, 3);
    let perm = [3usize, 0, 7, 1, 6, 2, 5, 4];
    let relabelled: Vec<AgentState> = perm.iter().map(|&p| agents[p]).collect();
    let mut ob = Observer::new(cfg);
    let a = ob.observe(&agents, &objects).unwrap();
    let b = ob.observe(&relabelled, &objects).unwrap();
    for (new_i, &old_i) in perm.iter().enumerate() {
        assert_eq!(sorted_rows(agent_set(&a, old_i)), sorted_rows(agent_set(&b, new_i)));
        assert_eq!(object_set(&a, old_i), object_set(&b, new_i));
        assert_eq!(a.flat().unwrap().row(old_i), b.flat().unwrap().row(new_i));
    }
}

#[test]
fn single_agent_and_no_objects_give_empty_sets() {
    let mut ob = Observer::new(ObserveConfig {
        velocities: true,
        object_types: false,
        ..ObserveConfig::default()
    });
    let obs = ob.observe(&[agent(0.1, 0.2, 0.3)], &[]).unwrap();
    assert_eq!(obs.batch_size(), 1);
    assert_eq!((obs.sets()[0].n_sets(), obs.sets()[0].n_rows(), obs.sets()[0].dim()), (1, 0, 7));
    assert_eq!((obs.sets()[1].n_sets(), obs.sets()[1].n_rows(), obs.sets()[1].dim()), (1, 0, 5));
    assert_eq!(obs.flat().unwrap().dim(), (1, 6));
}

#[test]
fn observations_feed_a_dme_policy() {
    use rand::SeedableRng;
    let spec: dme::SetNetworkSpec = toml::from_str(
        r#"
        sets = [
        { name = "agents", input_dim = 5, phi = [64], activation = "leaky_relu", pooling = "mean" },
        { name = "objects", input_dim = 5, phi = [64], activation = "relu", pooling = "max" },
        ]
        flat = { input_dim = 4, widths = [64], activation = "leaky_relu" }
        head = { widths = [64], activation = "leaky_relu", output_dim = 4 }
    "#,
    )
    .unwrap();
    let net = dme::SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0)).unwrap();
    let (agents, objects) = random_state(1, 10, 4);
    let obs = Observer::new(ObserveConfig::default()).observe(&agents, &objects).unwrap();
    let y = net.forward(&obs).unwrap();
    assert_eq!(y.dim(), (10, 4));
    assert!(y.iter().all(|v| v.is_finite()));
}

#[test]
fn flat_padded_layout_matches_the_original_size_and_the_sets() {
    use swarm_bench::sim::observe::{flat_padded, flat_padded_dim};
    let cfg = ObserveConfig::default();
    assert_eq!(
        flat_padded_dim(cfg, 10, 4),
        74,
        "the original's 74 values for 10 agents / 4 objects"
    );
    let (agents, objects) = random_state(5, 6, 3);
    let obs = Observer::new(cfg).observe(&agents, &objects).unwrap();
    let flat = flat_padded(&obs, cfg, 10, 4).unwrap();
    assert_eq!(flat.dim(), (6, 74));
    let row = flat.row(2);
    assert_eq!(
        row.slice(ndarray::s![..25]).to_vec(),
        agent_set(&obs, 2).iter().copied().collect::<Vec<_>>()
    );
    assert!(row.slice(ndarray::s![25..45]).iter().all(|&v| v == 0.0), "absent agents are zeros");
    assert_eq!(row.slice(ndarray::s![45..50]).to_vec(), object_set(&obs, 2).row(0).to_vec());
    assert_eq!(row[50], 1.0, "valid flag");
    assert!(
        row.slice(ndarray::s![63..69]).iter().all(|&v| v == 0.0),
        "the fourth object slot is empty"
    );
    assert_eq!(row.slice(ndarray::s![69..73]).to_vec(), obs.flat().unwrap().row(2).to_vec());
    assert_eq!(row[73], 3.0, "the number of objects");
    let e = flat_padded(&obs, cfg, 4, 4).unwrap_err().to_string();
    assert!(e.contains("more than the padding"), "{e}");
}
