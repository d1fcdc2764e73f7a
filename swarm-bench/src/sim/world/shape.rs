//! The objects' outlines (rectangles, discs, right triangles and the L, T and C shapes), each with
//! its area, its rapier collider (boxes about its centroid), a point test and its reach.

use rapier2d::prelude::*;

/// An object's outline, centred on its centroid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ObjectShape {
    /// A `w x h` rectangle (a square when `w == h`).
    Rect {
        /// Width (m).
        w: f32,
        /// Height (m).
        h: f32,
    },
    /// A disc.
    Circle {
        /// Radius (m).
        r: f32,
    },
    /// A right triangle with legs `w` (along x) and `h` (along y).
    Triangle {
        /// Width (m).
        w: f32,
        /// Height (m).
        h: f32,
    },
    /// An L in a `w x h` box: a vertical bar `w/2` wide on the left and a foot `h/3` high
    /// on the bottom right (two boxes).
    L {
        /// Width (m).
        w: f32,
        /// Height (m).
        h: f32,
    },
    /// A T in a `w x h` box: a bar `h/3` high across the top and a stem `w/3` wide below it
    /// (two boxes).
    T {
        /// Width (m).
        w: f32,
        /// Height (m).
        h: f32,
    },
    /// A C in a `w x h` box opening to the right: a back `w/3` wide and two arms `h/4` high
    /// (three boxes; the original used a box and two trapezoids).
    C {
        /// Width (m).
        w: f32,
        /// Height (m).
        h: f32,
    },
}

impl ObjectShape {
    /// The area (m²).
    pub fn area(self) -> f32 {
        match self {
            ObjectShape::Rect { w, h } => w * h,
            ObjectShape::Circle { r } => std::f32::consts::PI * r * r,
            ObjectShape::Triangle { w, h } => w * h / 2.0,
            ObjectShape::L { .. } | ObjectShape::T { .. } | ObjectShape::C { .. } => {
                let (boxes, n) = self.centred_boxes();
                boxes[..n].iter().map(|b| 4.0 * b[2] * b[3]).sum()
            }
        }
    }

    /// The compound forms' convex pieces as axis-aligned boxes `(centre x, centre y, half w,
    /// half h)`, relative to the area-weighted centroid of the pieces (the body's origin); the
    /// first `n` of the array are used. No allocation: drawing asks per pixel.
    fn centred_boxes(self) -> ([[f32; 4]; 3], usize) {
        // laid out in the [0, w] x [0, h] box first
        let (mut boxes, n) = match self {
            ObjectShape::L { w, h } => (
                [
                    [w / 4.0, h / 2.0, w / 4.0, h / 2.0],
                    [3.0 * w / 4.0, h / 6.0, w / 4.0, h / 6.0],
                    [0.0; 4],
                ],
                2,
            ),
            ObjectShape::T { w, h } => (
                [
                    [w / 2.0, 5.0 * h / 6.0, w / 2.0, h / 6.0],
                    [w / 2.0, h / 3.0, w / 6.0, h / 3.0],
                    [0.0; 4],
                ],
                2,
            ),
            ObjectShape::C { w, h } => (
                [
                    [w / 6.0, h / 2.0, w / 6.0, h / 2.0],
                    [2.0 * w / 3.0, h / 8.0, w / 3.0, h / 8.0],
                    [2.0 * w / 3.0, 7.0 * h / 8.0, w / 3.0, h / 8.0],
                ],
                3,
            ),
            _ => ([[0.0; 4]; 3], 0),
        };
        let area: f32 = boxes[..n].iter().map(|b| b[2] * b[3]).sum();
        if n > 0 {
            let cx = boxes[..n].iter().map(|b| b[0] * b[2] * b[3]).sum::<f32>() / area;
            let cy = boxes[..n].iter().map(|b| b[1] * b[2] * b[3]).sum::<f32>() / area;
            for b in &mut boxes[..n] {
                b[0] -= cx;
                b[1] -= cy;
            }
        }
        (boxes, n)
    }

    /// The rapier collider, centred on the shape's centroid (the body's origin); `None` for a
    /// triangle too thin to have a hull (the scenario check keeps sizes above
    /// [`MIN_OBJECT_SIZE`](crate::sim::scenario::MIN_OBJECT_SIZE), where every shape has one).
    pub(super) fn collider(self) -> Option<ColliderBuilder> {
        match self {
            ObjectShape::Rect { w, h } => Some(ColliderBuilder::cuboid(w / 2.0, h / 2.0)),
            ObjectShape::Circle { r } => Some(ColliderBuilder::ball(r)),
            ObjectShape::Triangle { w, h } => {
                let pts = [
                    Vector::new(-w / 3.0, -h / 3.0),
                    Vector::new(2.0 * w / 3.0, -h / 3.0),
                    Vector::new(-w / 3.0, 2.0 * h / 3.0),
                ];
                ColliderBuilder::convex_hull(&pts)
            }
            _ => {
                let (boxes, n) = self.centred_boxes();
                let parts = boxes[..n]
                    .iter()
                    .map(|b| {
                        (
                            rapier2d::math::Pose::translation(b[0], b[1]),
                            SharedShape::cuboid(b[2], b[3]),
                        )
                    })
                    .collect();
                Some(ColliderBuilder::compound(parts))
            }
        }
    }

    /// Whether the body-frame point `(u, v)` lies inside the shape (for drawing).
    pub fn contains(self, u: f32, v: f32) -> bool {
        match self {
            ObjectShape::Rect { w, h } => u.abs() <= w / 2.0 && v.abs() <= h / 2.0,
            ObjectShape::Circle { r } => u * u + v * v <= r * r,
            ObjectShape::Triangle { w, h } => {
                let (x, y) = (u + w / 3.0, v + h / 3.0);
                x >= 0.0 && y >= 0.0 && x / w + y / h <= 1.0
            }
            _ => {
                let (boxes, n) = self.centred_boxes();
                boxes[..n].iter().any(|b| (u - b[0]).abs() <= b[2] && (v - b[1]).abs() <= b[3])
            }
        }
    }

    /// The shape as convex polygons in the body frame (counter-clockwise `[u, v]` corners; a disc
    /// as a 32-gon), for drawing outside Rust (the episode page).
    pub fn outline(self) -> Vec<Vec<[f32; 2]>> {
        let rect = |cx: f32, cy: f32, hw: f32, hh: f32| {
            vec![[cx - hw, cy - hh], [cx + hw, cy - hh], [cx + hw, cy + hh], [cx - hw, cy + hh]]
        };
        match self {
            ObjectShape::Rect { w, h } => vec![rect(0.0, 0.0, w / 2.0, h / 2.0)],
            ObjectShape::Circle { r } => {
                let corner = |k: usize| {
                    let a = k as f32 * std::f32::consts::TAU / 32.0;
                    [r * a.cos(), r * a.sin()]
                };
                vec![(0..32).map(corner).collect()]
            }
            ObjectShape::Triangle { w, h } => {
                vec![vec![
                    [-w / 3.0, -h / 3.0],
                    [2.0 * w / 3.0, -h / 3.0],
                    [-w / 3.0, 2.0 * h / 3.0],
                ]]
            }
            _ => {
                let (boxes, n) = self.centred_boxes();
                boxes[..n].iter().map(|b| rect(b[0], b[1], b[2], b[3])).collect()
            }
        }
    }

    /// Radius of a disc around the centroid that holds the shape.
    pub fn reach(self) -> f32 {
        match self {
            ObjectShape::Circle { r } => r,
            ObjectShape::Rect { w, h }
            | ObjectShape::Triangle { w, h }
            | ObjectShape::L { w, h }
            | ObjectShape::T { w, h }
            | ObjectShape::C { w, h } => (w * w + h * h).sqrt(),
        }
    }
}
