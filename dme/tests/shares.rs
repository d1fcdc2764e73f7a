//! Pooling shares against brute force: arg-max and arg-min counted feature by feature, softmax
//! weights recomputed from phi's outputs and beta, uniform shares for mean and sum; phi's
//! outputs checked against the network's own pooled output; permutation equivariance; errors.

use dme::testing::reference_shares;
use dme::{shares, EmbeddingSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::{array, Array2};
use rand::{Rng, SeedableRng};

const ALL: [Pooling; 5] =
    [Pooling::Mean, Pooling::Max, Pooling::Softmax, Pooling::Sum, Pooling::Min];

fn network(seed: u64) -> SetNetwork<f64> {
    let mut e = EmbeddingSpec::new("agents", 3, vec![8, 6], ALL.to_vec());
    e.beta_init = dme::BetaInit::Uniform(-3.0, 3.0);
    let spec = SetNetworkSpec { sets: vec![e], flat: None, head: None };
    SetNetwork::new(spec, &mut rand::rngs::StdRng::seed_from_u64(seed)).unwrap()
}

fn input(lengths: &[usize], seed: u64) -> NetworkInput<f64> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let n: usize = lengths.iter().sum();
    let x = Array2::from_shape_fn((n, 3), |_| rng.random_range(-1.0..1.0));
    NetworkInput::new(vec![("agents", SetBatch::from_lengths(x, lengths).unwrap())], None).unwrap()
}

#[test]
fn network_shares_equal_brute_force_for_every_pooling() {
    let net = network(3);
    let x = input(&[4, 1, 0, 7], 11);
    let phi = net.phi(&x, "agents").unwrap();
    let beta: Vec<f64> = net.param("agents.beta").unwrap().iter().cloned().collect();
    // phi's outputs pooled are the network's output (no head: the concatenation)
    let pooled = dme::pool::forward(&ALL, &phi, Some(ndarray::ArrayView1::from(&beta))).unwrap();
    let out = net.forward(&x).unwrap();
    assert!((&pooled - &out).iter().all(|v| v.abs() < 1e-12));
    let got = &net.pooling_shares(&x).unwrap()[0];
    assert_eq!(got.dim(), (12, 5));
    for s in 0..phi.n_sets() {
        let h = phi.set(s).to_owned();
        let r0 = phi.offsets()[s];
        for (k, &p) in ALL.iter().enumerate() {
            let want = reference_shares(p, h.view(), &beta);
            for (i, w) in want.iter().enumerate() {
                assert!((got[[r0 + i, k]] - w).abs() < 1e-12, "{p:?} set {s} element {i}");
            }
            if !want.is_empty() {
                let total: f64 = (0..want.len()).map(|i| got[[r0 + i, k]]).sum();
                assert!((total - 1.0).abs() < 1e-12, "{p:?} set {s} sums to {total}");
            }
        }
    }
}

#[test]
fn shares_follow_a_permutation_of_the_elements() {
    let net = network(5);
    let x = input(&[6], 2);
    let perm = [3, 0, 5, 1, 4, 2];
    let rows = x.sets()[0].data().select(ndarray::Axis(0), &perm);
    let y = NetworkInput::new(vec![("agents", SetBatch::new(rows, vec![0, 6]).unwrap())], None)
        .unwrap();
    let (a, b) = (&net.pooling_shares(&x).unwrap()[0], &net.pooling_shares(&y).unwrap()[0]);
    for (new, &old) in perm.iter().enumerate() {
        for k in 0..ALL.len() {
            assert!((b[[new, k]] - a[[old, k]]).abs() < 1e-12);
        }
    }
}

#[test]
fn ties_split_the_share_and_empty_sets_have_none() {
    let h = SetBatch::new(array![[1.0f32, 0.0], [1.0, 2.0], [0.0, 2.0]], vec![0, 0, 3]).unwrap();
    let s = shares::shares(&[Pooling::Max, Pooling::Min], &h, None).unwrap();
    assert_eq!(s.column(0).to_vec(), vec![0.25, 0.5, 0.25]);
    assert_eq!(s.column(1).to_vec(), vec![0.5, 0.0, 0.5]);
}

#[test]
fn errors_name_what_is_wrong() {
    let h = SetBatch::new(array![[1.0f64, 0.0]], vec![0, 1]).unwrap();
    let e = shares::shares(&[Pooling::Softmax], &h, None).unwrap_err().to_string();
    assert!(e.contains("softmax shares need beta"), "{e}");
    let e = shares::shares(&[Pooling::Softmax], &h, Some(array![1.0].view())).unwrap_err();
    assert!(e.to_string().contains("beta: expected shape [2], found [1]"), "{e}");
    let e = shares::shares(&[Pooling::Softmax], &h, Some(array![1.0, f64::NAN].view()));
    assert!(e.unwrap_err().to_string().contains("beta"));
    let net = network(1);
    let e = net.phi(&input(&[2], 0), "objects").unwrap_err().to_string();
    assert!(e.contains("no set input \"objects\" (its sets: agents)"), "{e}");
}
