//! TRPO's parts against independent computations: the exact Fisher-vector product against a
//! finite-difference Hessian of the closed-form KL, conjugate gradient on a known system, KL and
//! entropy against numerical integration, GAE against hand values, the line search rejecting
//! bad steps, and the sampler's trajectory links.

use dme::{Activation, EmbeddingSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use dme::{FlatSpec, HeadSpec};
use ndarray::{array, Array2};
use rand::{Rng, SeedableRng};
use swarm_bench::rl::gae::{gae, Next};
use swarm_bench::rl::policy::{DiagGaussian, GaussianPolicy, LogStd};
use swarm_bench::rl::trpo::{
    conjugate_gradient, line_search, policy_step, Rejection, StepMeanScales, TrpoParams,
    TrpoParamsError,
};

fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// A tiny set policy: a softmax set input (so beta is among the parameters), a flat input, a
/// tanh head; two actions.
fn tiny_policy(mode: LogStd, seed: u64) -> GaussianPolicy<f64> {
    let out = if mode == LogStd::State { 4 } else { 2 };
    let spec = SetNetworkSpec {
        sets: vec![EmbeddingSpec::new("s", 2, vec![3], vec![Pooling::Softmax])
            .with_activation(Activation::Tanh)],
        flat: Some(FlatSpec::new(2, vec![])),
        head: Some(HeadSpec { activation: Activation::Tanh, ..HeadSpec::new(vec![3], out) }),
    };
    let mut net = SetNetwork::<f64>::new(spec, &mut rng(seed)).unwrap();
    // larger head weights than the paper's 0.01 so that the log-std really varies with the state
    let mut r = rng(seed + 1);
    let p: Vec<f64> = net.params().iter().map(|_| r.random_range(-0.8..0.8)).collect();
    net.set_params(&p).unwrap();
    GaussianPolicy::new(net, 2, mode, -0.3).unwrap()
}

fn tiny_obs(seed: u64) -> NetworkInput<f64> {
    let mut r = rng(seed);
    let lens = [2usize, 0, 3, 1, 2];
    let rows: usize = lens.iter().sum();
    let data = Array2::from_shape_fn((rows, 2), |_| r.random_range(-1.0..1.0));
    let flat = Array2::from_shape_fn((lens.len(), 2), |_| r.random_range(-1.0..1.0));
    NetworkInput::new(vec![("s", SetBatch::from_lengths(data, &lens).unwrap())], Some(flat))
        .unwrap()
}

fn mean_kl(old: &DiagGaussian, policy: &GaussianPolicy<f64>, obs: &NetworkInput<f64>) -> f64 {
    let new = policy.dist(obs).unwrap();
    let kl = old.kl(&new).unwrap();
    kl.iter().sum::<f64>() / kl.len() as f64
}

fn check_fvp_against_fd_hessian(mode: LogStd) {
    let mut policy = tiny_policy(mode, 3);
    let obs = tiny_obs(4);
    let theta0 = policy.params();
    let old = policy.dist(&obs).unwrap();
    let mut r = rng(5);
    let v: Vec<f64> = theta0.iter().map(|_| r.random_range(-1.0..1.0)).collect();
    let fvp = {
        let tape = policy.net().forward_tape(&obs).unwrap();
        policy.fisher_vector_product(&tape, &old, &v).unwrap()
    };
    // (H v)_i = d²/(ds dt) KL(θ0 + t v + s e_i) at 0, by central differences
    let h = 1e-4;
    let mut kl_at = |t: f64, i: usize, s: f64| {
        let mut th = theta0.clone();
        for (k, x) in th.iter_mut().enumerate() {
            *x += t * v[k];
        }
        th[i] += s;
        policy.set_params(&th).unwrap();
        mean_kl(&old, &policy, &obs)
    };
    let mut worst: f64 = 0.0;
    let scale = fvp.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (i, f) in fvp.iter().enumerate() {
        let hv =
            (kl_at(h, i, h) - kl_at(h, i, -h) - kl_at(-h, i, h) + kl_at(-h, i, -h)) / (4.0 * h * h);
        worst = worst.max((hv - f).abs());
    }
    assert!(scale > 1e-3, "a degenerate test: the FVP is ~0");
    assert!(
        worst < 1e-6 * scale.max(1.0),
        "{mode:?}: FVP differs from the FD Hessian of the KL by {worst:e} (scale {scale:e})"
    );
    // and KL is 0 with zero gradient at θ_old: a second-order quantity
    policy.set_params(&theta0).unwrap();
    assert!(mean_kl(&old, &policy, &obs).abs() < 1e-15);
}

#[test]
fn fisher_vector_product_is_the_hessian_of_the_kl_state_dependent_log_std() {
    check_fvp_against_fd_hessian(LogStd::State);
}

#[test]
fn fisher_vector_product_is_the_hessian_of_the_kl_free_log_std() {
    check_fvp_against_fd_hessian(LogStd::Free);
}

#[test]
fn conjugate_gradient_solves_a_known_spd_system() {
    let n = 8;
    let mut r = rng(9);
    let m = Array2::from_shape_fn((n, n), |_| r.random_range(-1.0..1.0));
    let a = m.dot(&m.t()) + Array2::<f64>::eye(n) * 0.5;
    let x_true: Vec<f64> = (0..n).map(|i| i as f64 - 3.5).collect();
    let b = a.dot(&ndarray::Array1::from(x_true.clone())).to_vec();
    let x = conjugate_gradient(
        |v: &[f64]| Ok::<_, ()>(a.dot(&ndarray::Array1::from(v.to_vec())).to_vec()),
        &b,
        3 * n,
        1e-24,
    )
    .unwrap();
    for (xi, ti) in x.iter().zip(&x_true) {
        assert!((xi - ti).abs() < 1e-8, "{x:?} vs {x_true:?}");
    }
    // a diagonal system with 3 distinct eigenvalues is solved exactly in 3 steps
    let d = [1.0, 2.0, 2.0, 5.0, 1.0];
    let b = [1.0, 1.0, 4.0, 5.0, -1.0];
    let x = conjugate_gradient(
        |v: &[f64]| Ok::<_, ()>(v.iter().zip(&d).map(|(a, b)| a * b).collect()),
        &b,
        3,
        0.0,
    )
    .unwrap();
    for i in 0..5 {
        assert!((x[i] - b[i] / d[i]).abs() < 1e-12);
    }
}

/// ∫ f over [-40, 40] by Simpson's rule.
fn integrate(f: impl Fn(f64) -> f64) -> f64 {
    let n = 200_000;
    let (a, b) = (-40.0, 40.0);
    let h = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for i in 1..n {
        s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

#[test]
fn kl_entropy_and_log_prob_match_numerical_integration() {
    let p = DiagGaussian { mean: array![[0.3, -1.0]], log_std: array![[-0.2, 0.4]] };
    let q = DiagGaussian { mean: array![[-0.5, 0.7]], log_std: array![[0.1, -0.3]] };
    let lnpdf = |m: f64, ls: f64, x: f64| {
        -(x - m).powi(2) / (2.0 * (2.0 * ls).exp()) - ls - 0.5 * (2.0 * std::f64::consts::PI).ln()
    };
    let pdf = |m: f64, ls: f64, x: f64| lnpdf(m, ls, x).exp();
    let (mut kl, mut ent) = (0.0, 0.0);
    for d in 0..2 {
        let (mp, lp, mq, lq) =
            (p.mean[[0, d]], p.log_std[[0, d]], q.mean[[0, d]], q.log_std[[0, d]]);
        kl += integrate(|x| pdf(mp, lp, x) * (lnpdf(mp, lp, x) - lnpdf(mq, lq, x)));
        ent += integrate(|x| -pdf(mp, lp, x) * lnpdf(mp, lp, x));
    }
    assert!((p.kl(&q).unwrap()[0] - kl).abs() < 1e-9, "KL {} vs {kl}", p.kl(&q).unwrap()[0]);
    assert!((p.entropy()[0] - ent).abs() < 1e-9, "entropy {} vs {ent}", p.entropy()[0]);
    // by hand, one dimension: KL(N(0,1) || N(1,2²)) = ln 2 + 2/8 - 1/2
    let a = DiagGaussian { mean: array![[0.0]], log_std: array![[0.0]] };
    let b = DiagGaussian { mean: array![[1.0]], log_std: array![[2f64.ln()]] };
    assert!((a.kl(&b).unwrap()[0] - (2f64.ln() - 0.25)).abs() < 1e-15);
    let lp = p.log_prob(array![[0.0, 0.0]].view()).unwrap()[0];
    assert!((lp - (pdf(0.3, -0.2, 0.0) * pdf(-1.0, 0.4, 0.0)).ln()).abs() < 1e-12);
    // wrong shapes are errors, not panics
    assert!(p.log_prob(array![[0.0]].view()).is_err());
    assert!(p.kl(&a).is_err());
}

#[test]
fn gae_matches_hand_computed_values_with_time_limit_bootstrapping() {
    // two agents interleaved: agent A = samples 0, 2, 4 (cut by the time limit after 4, the state
    // after it has value 2.0); agent B = samples 1, 3 (terminal after 3)
    let r = [1.0, 0.5, 2.0, -1.0, 0.0];
    let v = [0.2, 0.1, 0.4, 0.3, 1.0];
    let next =
        [Next::Sample(2), Next::Sample(3), Next::Sample(4), Next::Terminal, Next::Bootstrap(2.0)];
    let (g, l) = (0.9, 0.8);
    let (adv, ret) = gae(&r, &v, &next, g, l).unwrap();
    let d4 = 0.0 + 0.9 * 2.0 - 1.0; // bootstrapped
    let d2 = 2.0 + 0.9 * 1.0 - 0.4;
    let d0 = 1.0 + 0.9 * 0.4 - 0.2;
    let d3 = -1.0 - 0.3; // terminal
    let d1 = 0.5 + 0.9 * 0.3 - 0.1;
    let want = [d0 + 0.72 * (d2 + 0.72 * d4), d1 + 0.72 * d3, d2 + 0.72 * d4, d3, d4];
    for i in 0..5 {
        assert!((adv[i] - want[i]).abs() < 1e-12, "A[{i}] = {} vs {}", adv[i], want[i]);
        assert!((ret[i] - (want[i] + v[i])).abs() < 1e-12);
    }
    // the original's treatment of the time limit: the last step is terminal
    let mut next_t = next;
    next_t[4] = Next::Terminal;
    let (adv_t, _) = gae(&r, &v, &next_t, g, l).unwrap();
    assert!((adv_t[4] - (0.0 - 1.0)).abs() < 1e-12);
    // lambda = 1, gamma = 1: advantages are the returns-to-go minus the value
    let (a1, _) = gae(
        &[1.0, 1.0, 1.0],
        &[0.0; 3],
        &[Next::Sample(1), Next::Sample(2), Next::Terminal],
        1.0,
        1.0,
    )
    .unwrap();
    assert_eq!(a1, vec![3.0, 2.0, 1.0]);
    // links must point forward
    assert!(gae(&[0.0, 0.0], &[0.0, 0.0], &[Next::Sample(0), Next::Terminal], 0.9, 0.9).is_err());
}

fn batch_for(
    policy: &GaussianPolicy<f64>,
    obs: &NetworkInput<f64>,
    seed: u64,
) -> (Array2<f64>, Vec<f64>) {
    let d = policy.dist(obs).unwrap();
    let mut r = rng(seed);
    let actions = Array2::from_shape_fn(d.mean.dim(), |(i, j)| {
        d.mean[[i, j]] + d.log_std[[i, j]].exp() * r.random_range(-1.5..1.5)
    });
    let adv: Vec<f64> = (0..obs.batch_size()).map(|_| r.random_range(-1.0..1.0)).collect();
    (actions, adv)
}

#[test]
fn a_bad_step_is_rejected_and_the_parameters_restored() {
    let cfg = TrpoParams { normalize_advantages: false, ..TrpoParams::default() }.check().unwrap();
    for mode in [LogStd::State, LogStd::Free] {
        let mut policy = tiny_policy(mode, 11);
        let obs = tiny_obs(12);
        let (actions, adv) = batch_for(&policy, &obs, 13);
        let theta0 = policy.params();
        let old = policy.dist(&obs).unwrap();
        let logp_old = old.log_prob(actions.view()).unwrap();
        // the surrogate's gradient by finite differences, to build an ascent and a descent
        // direction
        let surr = |p: &mut GaussianPolicy<f64>, th: &[f64]| {
            p.set_params(th).unwrap();
            let lp = p.dist(&obs).unwrap().log_prob(actions.view()).unwrap();
            lp.iter().zip(&logp_old).zip(&adv).map(|((l, o), a)| (l - o).exp() * a).sum::<f64>()
                / adv.len() as f64
        };
        let g: Vec<f64> = (0..theta0.len())
            .map(|i| {
                let (mut a, mut b) = (theta0.clone(), theta0.clone());
                a[i] += 1e-6;
                b[i] -= 1e-6;
                (surr(&mut policy, &a) - surr(&mut policy, &b)) / 2e-6
            })
            .collect();
        policy.set_params(&theta0).unwrap();
        // descent: every fraction lowers the surrogate, so it is rejected and θ restored bit for
        // bit
        let down: Vec<f64> = g.iter().map(|x| -x * 1e-3).collect();
        let r = line_search(&mut policy, &obs, actions.view(), &adv, &old, &logp_old, &down, &cfg)
            .unwrap();
        assert_eq!(r.rejected, Some(Rejection::LineSearch), "{mode:?}");
        assert_eq!(policy.params(), theta0);
        // a step to infinity (non-finite values at every fraction) is rejected too
        let huge: Vec<f64> = g.iter().map(|x| x.signum() * 1e300).collect();
        let r = line_search(&mut policy, &obs, actions.view(), &adv, &old, &logp_old, &huge, &cfg)
            .unwrap();
        assert_eq!(r.rejected, Some(Rejection::LineSearch));
        assert_eq!(policy.params(), theta0);
        // too large an ascent step is halved until the KL fits
        let big: Vec<f64> = g.iter().map(|x| x * 50.0).collect();
        let r = line_search(&mut policy, &obs, actions.view(), &adv, &old, &logp_old, &big, &cfg)
            .unwrap();
        if r.rejected.is_none() {
            assert!(
                r.line_search_steps > 1 && r.kl <= 1.5 * cfg.max_kl && r.surrogate_gain > 0.0,
                "{r:?}"
            );
        }
        policy.set_params(&theta0).unwrap();
        // a real TRPO step improves the surrogate within the trust region
        let (r, _) = policy_step(&mut policy, &obs, actions.view(), &adv, &cfg, None).unwrap();
        assert_eq!(r.rejected, None, "{mode:?}: {r:?}");
        assert!(r.surrogate_gain > 0.0 && r.kl > 0.0 && r.kl <= 1.5 * cfg.max_kl, "{r:?}");
        let after = policy.dist(&obs).unwrap();
        let kl = old.kl(&after).unwrap().iter().sum::<f64>() / 5.0;
        assert!((kl - r.kl).abs() < 1e-12);
    }
}

#[test]
fn non_finite_advantages_reject_the_step() {
    let mut policy = tiny_policy(LogStd::State, 21);
    let obs = tiny_obs(22);
    let (actions, mut adv) = batch_for(&policy, &obs, 23);
    adv[2] = f64::NAN;
    let theta0 = policy.params();
    let cfg = TrpoParams { normalize_advantages: false, ..TrpoParams::default() }.check().unwrap();
    let (r, _) = policy_step(&mut policy, &obs, actions.view(), &adv, &cfg, None).unwrap();
    assert_eq!(r.rejected, Some(Rejection::NonFiniteGradient));
    assert_eq!(policy.params(), theta0);
}

#[test]
fn policy_files_round_trip_and_load_as_plain_dme_networks() {
    for mode in [LogStd::State, LogStd::Free] {
        let p = tiny_policy(mode, 31);
        let bytes = p.to_safetensors().unwrap();
        let q = GaussianPolicy::<f64>::from_safetensors(&bytes).unwrap();
        assert_eq!(p.params(), q.params());
        assert_eq!(q.mode(), mode);
        let net = SetNetwork::<f64>::from_safetensors(&bytes).unwrap();
        assert_eq!(net.params(), p.net().params());
        // a plain network file is not a policy file, and says so
        let plain = p.net().to_safetensors().unwrap();
        let err = GaussianPolicy::<f64>::from_safetensors(&plain).unwrap_err().to_string();
        assert!(err.contains("not a policy file"), "{err}");
    }
}

/// One test per bad value: `check()` refuses it with its own error variant, whose message
/// names the key, so a `TrpoConfig` that would make `policy_step` or `fit_value` panic
/// (`fvp_every = 0` was a `step_by(0)`, `value_minibatch = 0` a `chunks(0)`) cannot be built.
macro_rules! refused {
    ($($test:ident: $field:ident = $value:expr => $variant:pat, $message:literal;)*) => {$(
        #[test]
        fn $test() {
            let e = TrpoParams { $field: $value, ..TrpoParams::default() }.check().unwrap_err();
            assert!(matches!(e, $variant), "{e:?}");
            assert_eq!(e.to_string(), $message);
        }
    )*};
}

refused! {
    max_kl_zero: max_kl = 0.0 => TrpoParamsError::MaxKl(_), "trpo.max_kl = 0: must be finite and > \
        0";
    max_kl_nan: max_kl = f64::NAN => TrpoParamsError::MaxKl(_), "trpo.max_kl = NaN: must be finite \
        and > 0";
    cg_iters_zero: cg_iters = 0 => TrpoParamsError::CgIters(0), "trpo.cg_iters = 0: must be in \
        1..=1000";
    cg_iters_huge: cg_iters = usize::MAX => TrpoParamsError::CgIters(_), "trpo.cg_iters = \
        18446744073709551615: must be in 1..=1000";
    cg_damping_negative: cg_damping = -1.0 => TrpoParamsError::CgDamping(_), "trpo.cg_damping = \
        -1: must be finite and >= 0";
    fvp_every_zero: fvp_every = 0 => TrpoParamsError::FvpEvery, "trpo.fvp_every = 0: must be >= 1";
    line_search_steps_zero: line_search_steps = 0 => TrpoParamsError::LineSearchSteps(0),
        "trpo.line_search_steps = 0: must be in 1..=100";
    accept_kl_factor_below_one: accept_kl_factor = 0.5 => TrpoParamsError::AcceptKlFactor(_),
        "trpo.accept_kl_factor = 0.5: must be finite and >= 1";
    entropy_coef_infinite: entropy_coef = f64::INFINITY => TrpoParamsError::EntropyCoef(_),
        "trpo.entropy_coef = inf: must be finite";
    gamma_above_one: gamma = 1.5 => TrpoParamsError::Gamma(_),
        "trpo.gamma = 1.5: must be in (0, 1]";
    gamma_zero: gamma = 0.0 => TrpoParamsError::Gamma(_), "trpo.gamma = 0: must be in (0, 1]";
    lambda_negative: lambda = -0.1 => TrpoParamsError::Lambda(_), "trpo.lambda = -0.1: must be in \
        [0, 1]";
    value_lr_zero: value_lr = 0.0 => TrpoParamsError::ValueLr(_), "trpo.value_lr = 0: must be \
        finite and > 0";
    value_epochs_zero: value_epochs = 0 => TrpoParamsError::ValueEpochs(0), "trpo.value_epochs = \
        0: must be in 1..=1000";
    value_epochs_huge: value_epochs = 1 << 31 => TrpoParamsError::ValueEpochs(_),
        "trpo.value_epochs = 2147483648: must be in 1..=1000";
    value_minibatch_zero: value_minibatch = Some(0) => TrpoParamsError::ValueMinibatch(0),
        "trpo.value_minibatch = 0: must be in 1..=16777216";
    value_steps_per_epoch_zero: value_steps_per_epoch = Some(0) =>
        TrpoParamsError::ValueStepsPerEpoch(0), "trpo.value_steps_per_epoch = 0: must be in \
            1..=16777216";
    value_steps_per_epoch_huge: value_steps_per_epoch = Some(1 << 25) =>
        TrpoParamsError::ValueStepsPerEpoch(_), "trpo.value_steps_per_epoch = 33554432: must be in \
            1..=16777216";
}

#[test]
fn the_defaults_pass_their_checks() {
    assert_eq!(*TrpoParams::default().check().unwrap().params(), TrpoParams::default());
}

/// The value fit's arithmetic: minibatches of 64 by default; with `value_steps_per_epoch = 512`
/// (the original's) 512 Adam steps per epoch, the minibatch the samples / 512 but at least 64;
/// an explicit `value_minibatch` wins; the fit lowers the loss and the same minibatches give the
/// same network.
#[test]
fn the_value_fit_takes_512_steps_per_epoch_and_lowers_the_loss() {
    use dme::optim::{Adam, AdamConfig};
    use swarm_bench::rl::value::{fit_value, fit_value_in_order, shuffled_epochs};
    let n = 512 * 100;
    let mut r = rng(11);
    let data = Array2::<f32>::from_shape_fn((2 * n, 2), |_| r.random_range(-1.0..1.0));
    let x = SetBatch::from_lengths(data, &vec![2; n]).unwrap();
    let obs = NetworkInput::new(vec![("s", x.clone())], None).unwrap();
    // the target: the mean of the set's first column, which mean pooling can represent
    let targets: Vec<f64> =
        (0..n).map(|s| (x.data()[[2 * s, 0]] + x.data()[[2 * s + 1, 0]]) as f64 / 2.0).collect();
    let spec = SetNetworkSpec {
        sets: vec![EmbeddingSpec::new("s", 2, vec![4], vec![Pooling::Mean])],
        flat: None,
        head: Some(HeadSpec::new(vec![4], 1)),
    };
    let net0 = SetNetwork::<f32>::new(spec, &mut rng(12)).unwrap();
    let mse = |net: &SetNetwork<f32>| {
        let y = net.forward(&obs).unwrap();
        targets.iter().zip(y.iter()).map(|(t, &p)| (p as f64 - t).powi(2)).sum::<f64>() / n as f64
    };
    assert_eq!(TrpoParams::default().check().unwrap().value_fit().minibatch_for(n), 64);
    let cfg =
        TrpoParams { value_epochs: 2, value_steps_per_epoch: Some(512), ..TrpoParams::default() }
            .check()
            .unwrap();
    assert_eq!(cfg.value_fit().minibatch_for(n), 100);
    assert_eq!(cfg.value_fit().minibatch_for(1000), 64);
    let (mut net, mut adam) =
        (net0.clone(), Adam::new(AdamConfig::default(), net0.num_params()).unwrap());
    fit_value(&mut net, &mut adam, &obs, &targets, &cfg.value_fit(), &mut rng(13)).unwrap();
    assert_eq!(adam.steps(), 2 * 512);
    assert!(mse(&net) < 0.5 * mse(&net0), "{} against {}", mse(&net), mse(&net0));
    // the same minibatches drawn beforehand give the same parameters, bit for bit
    let (mut again, mut adam2) =
        (net0.clone(), Adam::new(AdamConfig::default(), net0.num_params()).unwrap());
    let epochs = shuffled_epochs(n, &cfg.value_fit(), &mut rng(13)).unwrap();
    fit_value_in_order(&mut again, &mut adam2, &obs, &targets, epochs).unwrap();
    assert_eq!(again.params(), net.params());
    // an explicit minibatch wins over the steps per epoch
    let cfg = TrpoParams {
        value_epochs: 1,
        value_minibatch: Some(n / 10),
        value_steps_per_epoch: Some(512),
        ..TrpoParams::default()
    }
    .check()
    .unwrap();
    let (mut net, mut adam) =
        (net0.clone(), Adam::new(AdamConfig::default(), net0.num_params()).unwrap());
    fit_value(&mut net, &mut adam, &obs, &targets, &cfg.value_fit(), &mut rng(13)).unwrap();
    assert_eq!(adam.steps(), 10);
}

/// A step with mean scales (the batch-divisor mean of swarm_bench::train::defect) equals a
/// plain step on a policy whose mean carries the scale when the step's and the Fisher
/// products' scales agree, leaves the step's scale on the policy, and the Fisher products' own
/// scale changes the step.
#[test]
fn a_scaled_policy_step_sets_the_step_and_fisher_scales() {
    let spec = SetNetworkSpec {
        sets: vec![EmbeddingSpec::new("s", 2, vec![3], vec![Pooling::Mean])
            .with_activation(Activation::Tanh)],
        flat: Some(FlatSpec::new(2, vec![])),
        head: Some(HeadSpec { activation: Activation::Tanh, ..HeadSpec::new(vec![3], 4) }),
    };
    let mut net = SetNetwork::<f64>::new(spec, &mut rng(51)).unwrap();
    let mut r = rng(52);
    let p: Vec<f64> = net.params().iter().map(|_| r.random_range(-0.8..0.8)).collect();
    net.set_params(&p).unwrap();
    let policy = GaussianPolicy::new(net, 2, LogStd::State, -0.3).unwrap();
    let obs = tiny_obs(53);
    let (actions, adv) = batch_for(&policy, &obs, 54);
    let cfg = TrpoParams { normalize_advantages: false, fvp_every: 2, ..TrpoParams::default() }
        .check()
        .unwrap();
    let scales = |fisher| StepMeanScales { set: "s".into(), step: 0.25, fisher, acting: 0.5 };
    let mut a = policy.clone();
    let (ra, _) =
        policy_step(&mut a, &obs, actions.view(), &adv, &cfg, Some(&scales(0.25))).unwrap();
    assert_eq!(ra.rejected, None, "{ra:?}");
    assert_eq!(a.net().mean_scale(0), Some(0.5), "the step leaves the acting scale");
    a.set_mean_scale("s", 0.25).unwrap();
    let mut b = policy.clone();
    b.set_mean_scale("s", 0.25).unwrap();
    policy_step(&mut b, &obs, actions.view(), &adv, &cfg, None).unwrap();
    assert_eq!(a.params(), b.params());
    let mut c = policy.clone();
    policy_step(&mut c, &obs, actions.view(), &adv, &cfg, Some(&scales(0.01))).unwrap();
    assert_ne!(c.params(), a.params(), "the Fisher products use their own scale");
    let mut plain = policy.clone();
    policy_step(&mut plain, &obs, actions.view(), &adv, &cfg, None).unwrap();
    assert_ne!(plain.params(), a.params(), "the scale changes the step");
}
