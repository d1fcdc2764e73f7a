//! The losses: exact reference values, cotangents against central finite differences, stability
//! for large logits, and their errors.

use dme::loss::{l1, mse, softmax_cross_entropy, Loss};
use dme::Error;
use ndarray::{array, Array2};

/// Central differences of `f` at `x`, compared with `loss.cotangent`.
fn check_cotangent(x: &Array2<f64>, loss: impl Fn(&Array2<f64>) -> Loss<f64>) {
    let g = loss(x).cotangent;
    let h = 1e-6;
    for idx in 0..x.len() {
        let (mut a, mut b) = (x.clone(), x.clone());
        a.as_slice_mut().unwrap()[idx] += h;
        b.as_slice_mut().unwrap()[idx] -= h;
        let fd = (loss(&a).value - loss(&b).value) / (2.0 * h);
        let an = g.as_slice().unwrap()[idx];
        assert!(
            (fd - an).abs() < 1e-7 * (1.0 + fd.abs()),
            "entry {idx}: finite difference {fd}, cotangent {an}"
        );
    }
}

#[test]
fn reference_values() {
    let ce =
        softmax_cross_entropy(array![[0.0f64, 0.0], [0.0, (3.0f64).ln()]].view(), &[0, 1]).unwrap();
    // ln 2 for the even pair; -ln(3/4) for the second
    assert!((ce.value - (2f64.ln() + (4.0f64 / 3.0).ln()) / 2.0).abs() < 1e-12, "{}", ce.value);
    assert_eq!(ce.cotangent, array![[-0.25, 0.25], [0.125, -0.125]]);
    let p = array![[1.0f64, 2.0], [0.0, -1.0]];
    let t = array![[0.0f64, 0.0], [0.0, 1.0]];
    let m = mse(p.view(), t.view()).unwrap();
    assert_eq!(m.value, (1.0 + 4.0 + 0.0 + 4.0) / 4.0);
    assert_eq!(m.cotangent, array![[0.5, 1.0], [0.0, -1.0]]);
    let a = l1(p.view(), t.view()).unwrap();
    assert_eq!(a.value, (1.0 + 2.0 + 0.0 + 2.0) / 4.0);
    assert_eq!(a.cotangent, array![[0.25, 0.25], [0.0, -0.25]]);
}

#[test]
fn cotangents_match_finite_differences() {
    let z = array![[0.3, -1.2, 2.0, 0.1], [1.5, 0.2, -0.7, 0.9], [-2.0, 3.1, 0.4, -0.5]];
    check_cotangent(&z, |z| softmax_cross_entropy(z.view(), &[2, 0, 1]).unwrap());
    let t = array![[0.1, 0.2, 0.3, 0.4], [1.0, -1.0, 0.5, 0.0], [0.0, 0.0, 2.0, -3.0]];
    check_cotangent(&z, |p| mse(p.view(), t.view()).unwrap());
    // away from the kink at p = t
    check_cotangent(&z, |p| l1(p.view(), t.view()).unwrap());
}

#[test]
fn large_logits_stay_finite() {
    let l = softmax_cross_entropy(array![[1e4f32, 0.0, -1e4], [3e38, -3e38, 0.0]].view(), &[0, 1])
        .unwrap();
    assert!(l.value.is_finite() && l.cotangent.iter().all(|g| g.is_finite()));
    // the first row is certain and right, the second certain and wrong by 6e38
    assert!((l.value - 3e38).abs() < 1e32, "{}", l.value);
}

#[test]
fn bad_input_is_a_typed_error() {
    let z = array![[0.0f32, 1.0, 2.0]];
    match softmax_cross_entropy(z.view(), &[3]).unwrap_err() {
        Error::Label { sample: 0, label: 3, classes: 3 } => {}
        e => panic!("{e}"),
    }
    assert!(softmax_cross_entropy(z.view(), &[0, 1]).unwrap_err().to_string().contains("labels"));
    assert!(softmax_cross_entropy(array![[f32::NAN, 0.0]].view(), &[0])
        .unwrap_err()
        .to_string()
        .contains("non-finite"));
    assert!(softmax_cross_entropy(Array2::<f32>::zeros((0, 3)).view(), &[])
        .unwrap_err()
        .to_string()
        .contains("empty batch"));
    let e = mse(array![[1.0f32, 2.0]].view(), array![[1.0f32]].view()).unwrap_err().to_string();
    assert!(e.contains("targets: expected shape [1, 2], found [1, 1]"), "{e}");
    assert!(l1(array![[1.0f32]].view(), array![[f32::INFINITY]].view()).is_err());
}

/// Rows of no columns have no mean: an error for every loss, as an empty batch is, not NaN.
#[test]
fn zero_columns_are_an_error() {
    let empty = Array2::<f32>::zeros((3, 0));
    for e in
        [mse(empty.view(), empty.view()).unwrap_err(), l1(empty.view(), empty.view()).unwrap_err()]
    {
        assert_eq!(e.to_string(), "input mismatch: predictions: rows of 0 columns have no loss");
    }
    assert!(softmax_cross_entropy(empty.view(), &[0, 0, 0])
        .unwrap_err()
        .to_string()
        .contains("rows of 0 columns"));
}
