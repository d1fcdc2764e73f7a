//! Drawing: bodies land where they are, in their colours, with the heading mark in front.

use swarm_bench::sim::world::{ObjectShape, ObjectSpec, Pose, World, WorldConfig};
use swarm_bench::viz::render::{draw, object_colour, HEADING, KILOBOT, TABLE};

fn px(frame: &[u8], size: usize, x: f32, y: f32) -> u8 {
    let col = ((x + 0.5) * size as f32) as usize;
    let row = ((0.5 - y) * size as f32) as usize;
    frame[row * size + col]
}

#[test]
fn bodies_are_drawn_where_they_are() {
    let objects = [
        (
            ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 },
            Pose { x: -0.2, y: 0.2, theta: 0.0 },
        ),
        (
            ObjectSpec { shape: ObjectShape::Circle { r: 0.05 }, kind: 1 },
            Pose { x: 0.25, y: -0.25, theta: 0.0 },
        ),
    ];
    let w = World::new(WorldConfig::default(), &[Pose { x: 0.1, y: 0.1, theta: 0.0 }], &objects)
        .unwrap();
    let size = 400;
    let f = draw(&w, size);
    assert_eq!(px(&f, size, -0.2, 0.2), object_colour(0));
    assert_eq!(px(&f, size, -0.16, 0.24), object_colour(0), "inside the square's corner");
    assert_eq!(px(&f, size, 0.25, -0.25), object_colour(1));
    assert_eq!(px(&f, size, 0.0, 0.0), TABLE);
    // the kilobot faces +x: its front half carries the heading mark, its back is body colour
    assert_eq!(px(&f, size, 0.11, 0.1), HEADING);
    assert_eq!(px(&f, size, 0.09, 0.105), KILOBOT);
    assert_eq!(f[0], 1, "walls frame the arena");
}
