//! Invariances, limits and exact derivatives of every pooling (proptest).

use dme::testing::{
    max_rel_diff, nonempty_ragged_batch, permute_within_sets, ragged_batch, repeat_elements,
};
use dme::SetBatch;
use dme::{pool, Pooling};
use ndarray::{Array1, Array2};
use proptest::prelude::*;

const ALL: [Pooling; 5] =
    [Pooling::Mean, Pooling::Max, Pooling::Softmax, Pooling::Sum, Pooling::Min];

fn beta_for(d: usize, b: f64) -> Array1<f64> {
    Array1::from_shape_fn(d, |j| b * (1.0 + 0.5 * j as f64))
}

fn fwd(p: Pooling, x: &SetBatch<f64>, beta: &Array1<f64>) -> Array2<f64> {
    pool::forward(&[p], x, Some(beta.view())).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Shuffling elements within sets leaves every pooling unchanged (relative 1e-12: only the
    /// order of floating-point sums changes).
    #[test]
    fn permutation_invariance(x in ragged_batch(3, 6, 8), seed in any::<u64>(), b in -5.0f64..5.0) {
        let beta = beta_for(3, b);
        let y = permute_within_sets(&x, seed);
        for p in ALL {
            prop_assert!(max_rel_diff(&fwd(p, &x, &beta), &fwd(p, &y, &beta)) <= 1e-12, "{p}");
        }
        let multi = [Pooling::Mean, Pooling::Softmax, Pooling::Max];
        let a = pool::forward(&multi, &x, Some(beta.view())).unwrap();
        let c = pool::forward(&multi, &y, Some(beta.view())).unwrap();
        prop_assert!(max_rel_diff(&a, &c) <= 1e-12);
    }

    /// Repeating every element k times: mean, max, min, softmax unchanged; sum times k.
    #[test]
    fn multiplicity_invariance(x in ragged_batch(2, 5, 6), k in 1usize..5, b in -5.0f64..5.0) {
        let beta = beta_for(2, b);
        let y = repeat_elements(&x, k);
        for p in [Pooling::Mean, Pooling::Max, Pooling::Min, Pooling::Softmax] {
            prop_assert!(max_rel_diff(&fwd(p, &x, &beta), &fwd(p, &y, &beta)) <= 1e-12, "{p}");
        }
        let s = fwd(Pooling::Sum, &x, &beta) * k as f64;
        prop_assert!(max_rel_diff(&s, &fwd(Pooling::Sum, &y, &beta)) <= 1e-12);
    }

    /// Padding (with arbitrary garbage in the padded slots) changes nothing, outputs or
    /// gradients: the padded+mask constructor gives the identical batch.
    #[test]
    fn padding_invariance(x in ragged_batch(2, 5, 5), extra in 1usize..4, garbage in -1e3f64..1e3) {
        let (p, m) = x.to_padded();
        let (n, l, d) = p.dim();
        let mut big = ndarray::Array3::from_elem((n, l + extra, d), garbage);
        big.slice_mut(ndarray::s![.., ..l, ..]).assign(&p);
        let mut bm = Array2::from_elem((n, l + extra), false);
        bm.slice_mut(ndarray::s![.., ..l]).assign(&m);
        let y = SetBatch::from_padded(big.view(), bm.view()).unwrap();
        prop_assert_eq!(&y, &x);
        let beta = beta_for(2, 1.0);
        let g = Array2::from_elem((n, 5 * d), 0.7);
        let a = pool::vjp(&ALL, &x, Some(beta.view()), g.view()).unwrap();
        let b = pool::vjp(&ALL, &y, Some(beta.view()), g.view()).unwrap();
        prop_assert_eq!(a, b);
    }

    /// Softmax limits: beta -> 0 is the mean; beta > 0 obeys max - m <= (N-1)/(e beta);
    /// beta < 0 mirrors it towards the min.
    #[test]
    fn softmax_limits(x in nonempty_ragged_batch(2, 5, 7), b in 0.5f64..200.0) {
        let n_max = (0..x.n_sets()).map(|s| x.set_len(s)).max().unwrap() as f64;
        let small = Array1::from_elem(2, 1e-9);
        prop_assert!(max_rel_diff(&fwd(Pooling::Softmax, &x, &small), &fwd(Pooling::Mean, &x,
            &small)) <= 1e-8);
        let pos = Array1::from_elem(2, b);
        let sm = fwd(Pooling::Softmax, &x, &pos);
        let mx = fwd(Pooling::Max, &x, &pos);
        let bound = (n_max - 1.0) / (std::f64::consts::E * b);
        for (s, m) in sm.iter().zip(mx.iter()) {
            prop_assert!(m - s >= -1e-12 && m - s <= bound + 1e-12, "max {m} softmax {s} bound \
                {bound}");
        }
        let neg = Array1::from_elem(2, -b);
        let sm = fwd(Pooling::Softmax, &x, &neg);
        let mn = fwd(Pooling::Min, &x, &neg);
        for (s, m) in sm.iter().zip(mn.iter()) {
            prop_assert!(s - m >= -1e-12 && s - m <= bound + 1e-12);
        }
    }

    /// VJP of every pooling (inputs and beta) against central differences, on inputs with no
    /// ties (continuous random values), and JVP consistency u·(Jv) = (Jᵀu)·v.
    #[test]
    fn gradients_match_finite_differences(x in ragged_batch(3, 4, 5), b in -3.0f64..3.0, seed in
        any::<u64>()) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let beta = beta_for(3, b);
        let u = Array2::from_shape_fn((x.n_sets(), 3 * ALL.len()), |_| rng.random_range(-1.0..1.0));
        let objective = |x: &SetBatch<f64>, beta: &Array1<f64>| -> f64 {
            let y = pool::forward(&ALL, x, Some(beta.view())).unwrap();
            (&y * &u).sum()
        };
        let (dx, db) = pool::vjp(&ALL, &x, Some(beta.view()), u.view()).unwrap();
        let db = db.unwrap();
        let eps = 1e-6;
        for i in 0..x.n_rows() * 3 {
            let mut d = x.data().to_owned();
            d.as_slice_mut().unwrap()[i] += eps;
            let fp = objective(&x.with_data(d.clone()).unwrap(), &beta);
            d.as_slice_mut().unwrap()[i] -= 2.0 * eps;
            let fm = objective(&x.with_data(d).unwrap(), &beta);
            let fd = (fp - fm) / (2.0 * eps);
            let a = dx.as_slice().unwrap()[i];
            prop_assert!((a - fd).abs() <= 1e-6 * (1.0 + a.abs()), "dx[{i}]: {a} vs {fd}");
        }
        for j in 0..3 {
            let mut bp = beta.clone(); bp[j] += eps;
            let mut bm = beta.clone(); bm[j] -= eps;
            let fd = (objective(&x, &bp) - objective(&x, &bm)) / (2.0 * eps);
            prop_assert!((db[j] - fd).abs() <= 1e-6 * (1.0 + fd.abs()), "dbeta[{j}]: {} vs {fd}",
                db[j]);
        }
        // forward mode against the same differences, and transposition
        let v = Array2::from_shape_fn((x.n_rows(), 3), |_| rng.random_range(-1.0..1.0));
        let vb = Array1::from_shape_fn(3, |_| rng.random_range(-1.0..1.0));
        let jv = pool::jvp(&ALL, &x, Some(beta.view()), v.view(), Some(vb.view())).unwrap();
        let lhs = (&jv * &u).sum();
        let rhs = (&dx * &v).sum() + db.dot(&vb);
        prop_assert!((lhs - rhs).abs() <= 1e-10 * (1.0 + lhs.abs()));
        let fp = pool::forward(&ALL, &x.with_data(&x.data() + &(&v * eps)).unwrap(), Some((&beta +
            &(&vb * eps)).view())).unwrap();
        let fm = pool::forward(&ALL, &x.with_data(&x.data() - &(&v * eps)).unwrap(), Some((&beta -
            &(&vb * eps)).view())).unwrap();
        let fd = (fp - fm) / (2.0 * eps);
        prop_assert!(max_rel_diff(&jv, &fd) <= 1e-6);
    }
}

#[test]
fn empty_sets_give_zeros_and_zero_gradients() {
    let x = SetBatch::new(ndarray::array![[1.0, 2.0]], vec![0, 0, 1, 1]).unwrap();
    let beta = Array1::from_elem(2, 3.0);
    let y = pool::forward(&ALL, &x, Some(beta.view())).unwrap();
    assert!(y.row(0).iter().chain(y.row(2).iter()).all(|&v| v == 0.0));
    let (dx, db) = pool::vjp(
        &ALL,
        &SetBatch::<f64>::empty(3, 2).unwrap(),
        Some(beta.view()),
        Array2::ones((3, 10)).view(),
    )
    .unwrap();
    assert_eq!(dx.dim(), (0, 2));
    assert_eq!(db.unwrap().to_vec(), vec![0.0, 0.0]);
}

#[test]
fn exact_ties_split_evenly_for_max_and_min() {
    // feature 0: three-way tie at the max; feature 1: two-way tie at the min
    let x = SetBatch::new(
        ndarray::array![[5.0, -1.0], [5.0, 3.0], [5.0, -1.0], [1.0, 0.0]],
        vec![0, 4],
    )
    .unwrap();
    let (dmax, _) =
        pool::vjp(&[Pooling::Max], &x, None, ndarray::array![[3.0, 2.0]].view()).unwrap();
    assert_eq!(dmax, ndarray::array![[1.0, 0.0], [1.0, 2.0], [1.0, 0.0], [0.0, 0.0]]);
    let (dmin, _) =
        pool::vjp(&[Pooling::Min], &x, None, ndarray::array![[4.0, 2.0]].view()).unwrap();
    assert_eq!(dmin, ndarray::array![[0.0, 1.0], [0.0, 0.0], [0.0, 1.0], [4.0, 0.0]]);
    // JVP: the mean of the tied tangents
    let t = ndarray::array![[1.0, 10.0], [2.0, 20.0], [6.0, 30.0], [9.0, 40.0]];
    let j = pool::jvp(&[Pooling::Max, Pooling::Min], &x, None, t.view(), None).unwrap();
    assert_eq!(j, ndarray::array![[3.0, 20.0, 9.0, 20.0]]);
}

#[test]
fn softmax_with_extreme_temperatures_reaches_max_and_min() {
    let x = SetBatch::<f64>::new(ndarray::array![[0.3, -2.0], [0.7, 4.0], [-0.1, 1.0]], vec![0, 3])
        .unwrap();
    for (b, want) in [(1e4f64, [0.7f64, 4.0]), (-1e4, [-0.1, -2.0])] {
        let beta = Array1::from_elem(2, b);
        let y = pool::forward(&[Pooling::Softmax], &x, Some(beta.view())).unwrap();
        assert!((y[[0, 0]] - want[0]).abs() < 1e-12 && (y[[0, 1]] - want[1]).abs() < 1e-12, "{y}");
        let (dx, db) =
            pool::vjp(&[Pooling::Softmax], &x, Some(beta.view()), Array2::ones((1, 2)).view())
                .unwrap();
        assert!(dx.iter().chain(db.unwrap().iter()).all(|v| v.is_finite()));
    }
}
