//! Activations and dense layers: derivatives against finite differences, VJP/JVP transposition.

use dme::layer::Dense;
use dme::testing::max_rel_diff;
use dme::Activation;
use ndarray::{Array1, Array2};
use proptest::prelude::*;

const ACTS: [Activation; 6] = [
    Activation::Identity,
    Activation::Relu,
    Activation::LeakyRelu(0.2),
    Activation::LeakyRelu(0.01),
    Activation::Tanh,
    Activation::Elu(1.0),
];

proptest! {
    /// d act(x)/dx from the output, against central differences, away from the kink at 0.
    #[test]
    fn activation_derivatives(x in prop::collection::vec(prop_oneof![-3.0f64..-1e-3, 1e-3f64..3.0],
        1..20)) {
        for a in ACTS {
            let mut y = x.clone();
            a.apply(&mut y);
            let mut d = vec![1.0; x.len()];
            a.scale_by_derivative(&y, &mut d);
            let eps = 1e-7;
            for i in 0..x.len() {
                let (mut p, mut m) = ([x[i] + eps], [x[i] - eps]);
                a.apply(&mut p);
                a.apply(&mut m);
                let fd = (p[0] - m[0]) / (2.0 * eps);
                prop_assert!((d[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()), "{a} at {}: {} vs {fd}",
                    x[i], d[i]);
            }
        }
    }

    /// Dense VJP (input, weight, bias) and JVP against central differences; transposition.
    #[test]
    fn dense_derivatives(seed in any::<u64>(), n in 1usize..6, din in 1usize..5, dout in 1usize..5,
        k in 0usize..6) {
        use rand::{Rng, SeedableRng};
        let mut r = rand::rngs::StdRng::seed_from_u64(seed);
        let mut m = |a: usize, b: usize| Array2::from_shape_fn((a, b), |_|
            r.random_range(-1.0..1.0));
        let (w, x, dy, dx, dw) = (m(dout, din), m(n, din), m(n, dout), m(n, din), m(dout, din));
        let b = Array1::from_shape_fn(dout, |i| 0.1 * i as f64 - 0.2);
        let db = Array1::from_shape_fn(dout, |i| 0.3 - 0.05 * i as f64);
        let act = ACTS[k];
        let layer = Dense::new(w.view(), b.view(), act).unwrap();
        let y = layer.forward(x.view()).unwrap();
        // keep away from kinks: skip draws with a pre-activation within 1e-4 of 0
        let pre = x.dot(&w.t()) + &b;
        prop_assume!(pre.iter().all(|v| v.abs() > 1e-4));
        let g = layer.vjp(x.view(), y.view(), dy.view()).unwrap();
        let eps = 1e-6;
        let f = |x: &Array2<f64>, w: &Array2<f64>, b: &Array1<f64>| (Dense::new(w.view(), b.view(),
            act).unwrap().forward(x.view()).unwrap() * &dy).sum();
        let j = layer.jvp(x.view(), y.view(), dx.view(), dw.view(), db.view()).unwrap();
        let fd_j = (Dense::new((&w + &(&dw * eps)).view(), (&b + &(&db * eps)).view(),
            act).unwrap().forward((&x + &(&dx * eps)).view()).unwrap()
            - Dense::new((&w - &(&dw * eps)).view(), (&b - &(&db * eps)).view(),
                act).unwrap().forward((&x - &(&dx * eps)).view()).unwrap())
            / (2.0 * eps);
        prop_assert!(max_rel_diff(&j, &fd_j) <= 1e-6);
        for i in 0..n * din {
            let mut xp = x.clone(); xp.as_slice_mut().unwrap()[i] += eps;
            let mut xm = x.clone(); xm.as_slice_mut().unwrap()[i] -= eps;
            let fd = (f(&xp, &w, &b) - f(&xm, &w, &b)) / (2.0 * eps);
            prop_assert!((g.x.as_slice().unwrap()[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()));
        }
        for i in 0..dout * din {
            let mut wp = w.clone(); wp.as_slice_mut().unwrap()[i] += eps;
            let mut wm = w.clone(); wm.as_slice_mut().unwrap()[i] -= eps;
            let fd = (f(&x, &wp, &b) - f(&x, &wm, &b)) / (2.0 * eps);
            prop_assert!((g.weight.as_slice().unwrap()[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()));
        }
        for i in 0..dout {
            let mut bp = b.clone(); bp[i] += eps;
            let mut bm = b.clone(); bm[i] -= eps;
            let fd = (f(&x, &w, &bp) - f(&x, &w, &bm)) / (2.0 * eps);
            prop_assert!((g.bias[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()));
        }
        let lhs = (&j * &dy).sum();
        let rhs = (&g.x * &dx).sum() + (&g.weight * &dw).sum() + g.bias.dot(&db);
        prop_assert!((lhs - rhs).abs() <= 1e-12 * (1.0 + lhs.abs()));
    }
}

#[test]
fn dense_rejects_mismatched_shapes() {
    let w = Array2::<f64>::zeros((3, 2));
    let e =
        Dense::new(w.view(), Array1::zeros(2).view(), Activation::Relu).unwrap_err().to_string();
    assert!(e.contains("dense bias: expected shape [3], found [2]"), "{e}");
    let b3 = Array1::zeros(3);
    let d = Dense::new(w.view(), b3.view(), Activation::Relu).unwrap();
    let e = d.forward(Array2::zeros((4, 5)).view()).unwrap_err().to_string();
    assert!(e.contains("dense input: expected shape [4, 2], found [4, 5]"), "{e}");
}

#[test]
fn tanh_matches_the_standard_library() {
    // dme's tanh runs through its vectorised exp; it must agree with libm everywhere
    let xs: Vec<f64> = (-4000..=4000)
        .map(|i| i as f64 * 0.005)
        .chain([1e-300, -1e-12, 0.0625, -0.0625, 30.0, -700.0, 1e6])
        .collect();
    let mut y64 = xs.clone();
    Activation::Tanh.apply(&mut y64);
    for (x, y) in xs.iter().zip(&y64) {
        let e = x.tanh();
        assert!((y - e).abs() <= 16.0 * f64::EPSILON * e.abs(), "f64 tanh({x}) = {y}, libm {e}");
    }
    let mut y32: Vec<f32> = xs.iter().map(|&x| x as f32).collect();
    Activation::Tanh.apply(&mut y32);
    for (x, y) in xs.iter().zip(&y32) {
        let e = (*x as f32).tanh();
        assert!((y - e).abs() <= 8.0 * f32::EPSILON * e.abs(), "f32 tanh({x}) = {y}, libm {e}");
    }
    let mut nan = [f32::NAN, 1.0];
    Activation::Tanh.apply(&mut nan);
    assert!(nan[0].is_nan(), "NaN must stay NaN");
}
