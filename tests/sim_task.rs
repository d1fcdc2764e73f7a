//! Task rewards and metrics against hand-computed values.

use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::task::{segregation_reward, GroupWeight, Task, TaskMetrics};
use swarm_bench::sim::world::{ObjectShape, ObjectSpec, ObjectState, Pose};

fn obj(x: f32, y: f32, theta: f32, kind: u8) -> ObjectState {
    ObjectState {
        pose: Pose { x, y, theta },
        spec: ObjectSpec { shape: ObjectShape::Rect { w: 0.08, h: 0.08 }, kind },
    }
}

fn near(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn push_and_assemble() {
    let before = [obj(0.0, 0.0, 0.0, 0), obj(0.3, 0.0, 0.0, 0), obj(0.0, 0.4, 0.0, 0)];
    let after = [obj(0.0, 0.0, 0.0, 0), obj(0.3, 0.1, 0.0, 0), obj(0.0, 0.3, 0.0, 0)];
    assert!(near(Task::Push.reward(&before, &after), 0.2));
    // pairs: (0,1) 0.3 -> sqrt(0.1); (0,2) 0.4 -> 0.3; (1,2) 0.5 -> sqrt(0.09 + 0.04)
    let want = (0.3 - 0.1f32.sqrt()) + 0.1 + (0.5 - 0.13f32.sqrt());
    assert!(near(Task::Assemble.reward(&before, &after), want));
    assert_eq!(Task::Push.reward(&before, &before), 0.0);
}

#[test]
fn segregate_follows_the_paper() {
    let before = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.4, 0.0, 0.0, 0),
        obj(0.0, 0.1, 0.0, 1),
        obj(0.4, 0.1, 0.0, 1),
    ];
    // group 0 closes from 0.4 to 0.2 apart, its mean stays: r = 1.5 * (0.2 / 2 + 0) / 2
    let after = [
        obj(0.1, 0.0, 0.0, 0),
        obj(0.3, 0.0, 0.0, 0),
        obj(0.0, 0.1, 0.0, 1),
        obj(0.4, 0.1, 0.0, 1),
    ];
    assert!(near(Task::Segregate.reward(&before, &after), 0.075));
    // group 1 moves away by 0.1: the group means separate, r_mu = 0.1 / 2
    let apart = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.4, 0.0, 0.0, 0),
        obj(0.0, 0.2, 0.0, 1),
        obj(0.4, 0.2, 0.0, 1),
    ];
    assert!(near(Task::Segregate.reward(&before, &apart), 0.05));
}

#[test]
fn the_original_codes_segregation_reward_averages_each_group_over_its_pairs() {
    // three of type 0 (3 pairs), one of type 1 (no pairs: its group adds nothing)
    let before = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.4, 0.0, 0.0, 0),
        obj(0.0, 0.3, 0.0, 0),
        obj(-0.3, -0.3, 0.0, 1),
    ];
    let after = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.3, 0.0, 0.0, 0),
        obj(0.0, 0.3, 0.0, 0),
        obj(-0.3, -0.3, 0.0, 1),
    ];
    // the pairs of type 0 close by 0.1 (0-1) and 0.5 - sqrt(0.18) (1-2); the type-0 mean moves
    // from (0.4/3, 0.1) to (0.1, 0.1), towards the type-1 object at (-0.3, -0.3)
    let closed = 0.1 + 0.5 - 0.18f32.sqrt();
    let mean_gap = |x: f32| ((x + 0.3f32).powi(2) + 0.16).sqrt();
    let r_mu = (mean_gap(0.1) - mean_gap(0.4 / 3.0)) / 2.0;
    let size = 1.5 * (closed / 3.0) / 2.0 + r_mu;
    let pairs = 1.5 * (closed / 3.0) / 2.0 + r_mu;
    assert!(near(segregation_reward(&before, &after, GroupWeight::Size), size));
    assert!(near(Task::Segregate.reward(&before, &after), size));
    // three objects have three pairs, so here the two weights agree; four do not
    assert!(near(segregation_reward(&before, &after, GroupWeight::Pairs), pairs));
    let four = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.4, 0.0, 0.0, 0),
        obj(0.0, 0.3, 0.0, 0),
        obj(0.4, 0.3, 0.0, 0),
    ];
    let closer = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.3, 0.0, 0.0, 0),
        obj(0.0, 0.3, 0.0, 0),
        obj(0.4, 0.3, 0.0, 0),
    ];
    let by_size = segregation_reward(&four, &closer, GroupWeight::Size);
    assert!(
        by_size != 0.0
            && near(segregation_reward(&four, &closer, GroupWeight::Pairs), by_size * 4.0 / 6.0)
    );
    assert_eq!(segregation_reward(&[], &[], GroupWeight::Pairs), 0.0);

    // a scenario's pair_reward picks the weight
    let scenario = |reward: &str| {
        Scenario::from_toml(&format!(
            "task = \"segregate\"\n{reward}\n[agents]\ncount = 2\n[[objects]]\nshape = \
                \"square\"\nsize = 0.08\ncount = 4\n"
        ))
        .unwrap()
    };
    assert_eq!(scenario("").reward(&four, &closer), by_size);
    assert_eq!(
        scenario("pair_reward = \"mean-over-pairs\"").reward(&four, &closer),
        segregation_reward(&four, &closer, GroupWeight::Pairs)
    );
}

#[test]
fn object_types_beyond_the_one_hot_are_refused() {
    let text = |kind: u8| {
        format!(
            "task = \"segregate\"\n[agents]\ncount = 2\n[[objects]]\nshape = \"square\"\nsize \
            = 0.08\nkind = {kind}\ncount = 1\n"
        )
    };
    assert!(Scenario::from_toml(&text(1)).is_ok());
    let e = Scenario::from_toml(&text(2)).unwrap_err().to_string();
    assert!(e.contains("objects[0].kind = 2") && e.contains("0 or 1"), "{e}");
}

#[test]
fn move_to_center_includes_the_orientation_term() {
    let before = [obj(0.3, 0.4, 0.0, 0)];
    let after = [obj(0.24, 0.32, 0.5, 0)];
    assert!(near(Task::MoveToCenter.reward(&before, &after), 0.1 + 0.0005));
}

#[test]
fn metrics_of_two_groups() {
    let objs = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.4, 0.0, 0.0, 0),
        obj(0.0, 0.1, 0.0, 1),
        obj(0.4, 0.1, 0.0, 1),
    ];
    let m = TaskMetrics::of(&objs);
    let d = 0.17f32.sqrt();
    assert!(near(m.mean_pairwise_distance, (0.4 + 0.1 + d + d + 0.1 + 0.4) / 6.0));
    assert!(near(m.within_group_spread, 0.2));
    assert!(near(m.between_group_distance, 0.1));
    assert!(near(m.type_spread[0], 0.2) && near(m.type_spread[1], 0.2));
    assert_eq!(TaskMetrics::of(&[]), TaskMetrics::default());
    // type 0 gathered, type 1 not: the spreads tell which
    let one = [
        obj(0.0, 0.0, 0.0, 0),
        obj(0.1, 0.0, 0.0, 0),
        obj(-0.3, 0.0, 0.0, 1),
        obj(0.3, 0.0, 0.0, 1),
    ];
    let m = TaskMetrics::of(&one);
    assert!(near(m.type_spread[0], 0.05) && near(m.type_spread[1], 0.3), "{m:?}");
    assert!(near(m.within_group_spread, 0.175));
    // a type with no objects has no spread
    assert_eq!(TaskMetrics::of(&one[..2]).type_spread[1], 0.0);
}
