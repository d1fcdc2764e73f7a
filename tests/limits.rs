//! The documented limits (docs/reliability.md): the largest real uses stay inside them, and
//! one step beyond each is a typed error naming the size, before anything is allocated.

use dme::{limits, Error, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::SeedableRng;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::train::{TrainConfig, Trainer};

const SCENARIO: &str =
    "task = \"assemble\"\nepisode_length = 512\n[agents]\ncount = 10\n[[objects]]\nshape = \
        \"square\"\nsize = 0.1\ncount = 4\n";

#[test]
fn the_paper_scale_config_is_inside_the_limits() {
    let text = std::fs::read_to_string("configs/assembly-paper-run.toml").unwrap();
    let c = TrainConfig::from_toml(&text, &[]).unwrap();
    let samples = c.envs() * c.steps_per_env() * c.record_agents();
    assert_eq!(c.envs() * c.steps_per_env(), 81_920);
    assert!(samples <= swarm_bench::train::MAX_SAMPLES, "{samples}");
    Trainer::new(c).unwrap();
}

#[test]
fn a_swarm_of_100_agents_is_inside_the_limits() {
    let s = Scenario::from_toml(&SCENARIO.replace("count = 10", "count = 100")).unwrap();
    let env = Env::new(&s, 3).unwrap();
    assert_eq!(env.world().agents().len(), 100);
}

#[test]
fn thirty_two_clouds_of_4096_points_are_inside_the_limits() {
    let spec: SetNetworkSpec = toml::from_str(
        "[[sets]]\nname = \"points\"\ninput_dim = 3\nphi = [64, 128]\npooling = [\"max\", \
            \"softmax\"]\n[head]\nwidths = [64]\noutput_dim = 8\n",
    )
    .unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
    let points =
        Array2::from_shape_fn((32 * 4096, 3), |(i, j)| ((i * 3 + j) % 17) as f32 / 17.0 - 0.5);
    let batch = SetBatch::from_lengths(points, &[4096; 32]).unwrap();
    let y = net.forward(&NetworkInput::new(vec![("points", batch)], None).unwrap()).unwrap();
    assert_eq!(y.dim(), (32, 8));
}

fn limit_of(e: Error) -> &'static str {
    match e {
        Error::Limit { name, .. } => name,
        other => panic!("not a limit error: {other}"),
    }
}

#[test]
fn one_step_beyond_each_dme_limit_is_refused_by_name() {
    let mlp = |input: usize, hidden: Vec<usize>, out: usize| {
        SetNetworkSpec::mlp(input, hidden, dme::Activation::Relu, out)
    };
    let build = |s: SetNetworkSpec| {
        SetNetwork::<f32>::new(s, &mut rand::rngs::StdRng::seed_from_u64(0)).map(|_| ())
    };
    assert_eq!(limit_of(build(mlp(limits::MAX_WIDTH + 1, vec![], 1)).unwrap_err()), "MAX_WIDTH");
    assert_eq!(limit_of(build(mlp(1, vec![], usize::MAX)).unwrap_err()), "MAX_WIDTH");
    // 4,096 x 4,096 weights and more: widths inside the limit, parameters beyond it
    let e = build(mlp(4096, vec![4096], 4096)).unwrap_err();
    assert!(
        e.to_string()
            .contains("the number of parameters is 33562624, beyond the limit of 16777216"),
        "{e}"
    );
    assert_eq!(limit_of(SetBatch::<f32>::empty(limits::MAX_SETS + 1, 1).unwrap_err()), "MAX_SETS");
    assert_eq!(limit_of(SetBatch::<f32>::empty(1 << 20, 64).unwrap_err()), "MAX_SET_SLOTS");
    assert_eq!(limit_of(SetBatch::<f32>::empty(usize::MAX, 1).unwrap_err()), "MAX_SETS");
    let e = SetBatch::<f32>::new(Array2::zeros((2, 0)), vec![0, 2]).unwrap_err();
    assert!(e.to_string().contains("no columns"), "{e}");
    let one = SetBatch::<f32>::new(Array2::ones((1, 4)), vec![0, 1]).unwrap();
    assert_eq!(limit_of(one.select(&vec![0; limits::MAX_SETS + 1]).unwrap_err()), "MAX_SETS");
    assert!(dme::pool::forward(&[Pooling::Max], &one, None).is_ok());
}

#[test]
fn one_step_beyond_each_scenario_and_run_limit_is_refused_by_name() {
    let refused = |text: String, field: &str| {
        let e = Scenario::from_toml(&text).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    };
    refused(SCENARIO.replace("count = 10", "count = 513"), "agents.count");
    refused(SCENARIO.replace("count = 10", "count = [1, 1000000000]"), "agents.count");
    refused(
        SCENARIO.replace("size = 0.1\ncount = 4", "size = 0.01\ncount = 257"),
        "objects[0].count",
    );
    // 150 squares of 0.1 m: 1.5 m² of objects in a 0.49 m² square
    refused(SCENARIO.replace("count = 4", "count = 150"), "half the 0.7 m x 0.7 m square");
    refused(
        SCENARIO.replace("episode_length = 512", "episode_length = 512\nsubsteps = 4294967296"),
        "substeps",
    );
    refused(SCENARIO.replace("episode_length = 512", "episode_length = 100001"), "episode_length");
    let run = std::fs::read_to_string("configs/assembly-quick.toml").unwrap();
    let e = TrainConfig::from_toml(&run, &["envs=4097".into()]).unwrap_err().to_string();
    assert!(e.contains("envs = 4097: at most 4096"), "{e}");
    let e = TrainConfig::from_toml(&run, &["envs=4096".into(), "steps_per_env=100000".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("samples per iteration: at most 16,777,216"), "{e}");
}

#[test]
fn an_overflowing_softmax_names_its_set_and_feature() {
    let spec: SetNetworkSpec = toml::from_str(
        "[[sets]]\nname = \"agents\"\ninput_dim = 2\nphi = []\npooling = \
            \"softmax\"\nbeta_init = \"constant(1e30)\"\n",
    )
    .unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0)).unwrap();
    let x = SetBatch::new(ndarray::array![[1.0f32, 1e10], [2.0, -1e10]], vec![0, 2]).unwrap();
    let input = NetworkInput::new(vec![("agents", x.clone())], None).unwrap();
    let e = net.forward(&input).unwrap_err().to_string();
    assert!(
        e.contains("Softmax pooling of set \"agents\", feature 1")
            && e.contains("3.4028234663852886e38"),
        "{e}"
    );
    assert!(net.forward_tape(&input).is_err());
    // the same through the pooling API, and a mean that overflows
    let beta = ndarray::Array1::from_elem(2, 1e30f32);
    let e = dme::pool::forward(&[Pooling::Softmax], &x, Some(beta.view())).unwrap_err().to_string();
    assert!(e.contains("feature 1"), "{e}");
    // the sums are kept in f64 (dme's sum module): a mean near f32's limit is exact, a sum
    // beyond it an error
    let big = SetBatch::new(ndarray::array![[3e38f32], [3e38]], vec![0, 2]).unwrap();
    assert_eq!(dme::pool::forward(&[Pooling::Mean], &big, None).unwrap()[[0, 0]], 3e38);
    let e = dme::pool::forward(&[Pooling::Sum], &big, None).unwrap_err().to_string();
    assert!(e.contains("the sum over the set overflows"), "{e}");
    // initial values beyond f32 are refused when the network is built
    let spec: SetNetworkSpec = toml::from_str(
        "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \
            \"softmax\"\nbeta_init = \"constant(1e39)\"\n",
    )
    .unwrap();
    let e = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("sets[0].beta_init") && e.contains("f32"), "{e}");
}

fn spec_of(toml_text: &str) -> SetNetworkSpec {
    toml::from_str(toml_text).unwrap()
}

fn f32_net(spec: SetNetworkSpec) -> Result<SetNetwork<f32>, Error> {
    SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))
}

/// A number that is finite as the spec's f64 but not in the network's type, or a derived range
/// that is not finite, is refused when the network is built, by its field.
#[test]
fn spec_values_beyond_the_network_type_are_refused_by_field() {
    // the width of uniform(-1e308, 1e308) is +inf in f64 itself (rand's range panicked on it)
    let set = "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\n";
    let e =
        toml::from_str::<SetNetworkSpec>(&format!("{set}beta_init = \"uniform(-1e308, 1e308)\"\n"))
            .unwrap_err()
            .to_string();
    assert!(
        e.contains("uniform(LOW, HIGH) needs a finite width") && e.contains("beta_init"),
        "{e}"
    );
    let spec = SetNetworkSpec {
        sets: vec![dme::EmbeddingSpec::new("a", 2, vec![4], vec![Pooling::Softmax])
            .with_beta_init(dme::BetaInit::Uniform(-1e308, 1e308))],
        flat: None,
        head: None,
    };
    let e = SetNetwork::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))
        .expect_err("refused in f64 too")
        .to_string();
    assert!(e.contains("sets[0].beta_init") && e.contains("finite width"), "{e}");
    // elu's alpha of 1e308 is +inf in f32, in phi and in the head; an f64 network takes it
    let e = f32_net(spec_of(&format!("{set}activation = \"elu(1e308)\"\n")))
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("sets[0].activation") && e.contains("1e308 is beyond the range of f32"),
        "{e}"
    );
    let head = "[flat]\ninput_dim = 2\n[head]\nwidths = [4]\noutput_dim = 1\nactivation = \
        \"elu(1e308)\"\n";
    let e = f32_net(spec_of(head)).expect_err("refused").to_string();
    assert!(e.contains("head.activation"), "{e}");
    assert!(
        SetNetwork::<f64>::new(spec_of(head), &mut rand::rngs::StdRng::seed_from_u64(0)).is_ok()
    );
    // an initialiser's scale beyond f32
    let e = f32_net(spec_of(&format!("{set}init = \"normc(1e39)\"\n")))
        .expect_err("refused")
        .to_string();
    assert!(e.contains("sets[0].init"), "{e}");
    // a file that claims such a spec is refused the same way
    let ok = f32_net(spec_of(&format!("{set}activation = \"elu(1.0)\"\n"))).unwrap();
    let bytes = ok.to_safetensors().unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap().replacen("elu(1)", "elu(1e308)", 1);
    let mut edited = (header.len() as u64).to_le_bytes().to_vec();
    edited.extend(header.as_bytes());
    edited.extend(&bytes[8 + n..]);
    let e = SetNetwork::<f32>::from_safetensors(&edited).expect_err("refused").to_string();
    assert!(e.contains("sets[0].activation"), "{e}");
}

/// A flat input of 0 columns carries no sample count: refused, so that concatenating and
/// selecting inputs stays consistent.
#[test]
fn a_flat_input_of_no_columns_is_refused() {
    let e = NetworkInput::<f32>::new(vec![], Some(Array2::zeros((3, 0)))).unwrap_err().to_string();
    assert!(e.contains("the flat input has 0 columns"), "{e}");
    let x = SetBatch::new(Array2::<f32>::ones((2, 1)), vec![0, 1, 2]).unwrap();
    assert!(NetworkInput::new(vec![("x", x)], Some(Array2::<f32>::zeros((2, 0)))).is_err());
    // with columns, a concatenation selects as its parts do
    let a = NetworkInput::<f32>::new(vec![], Some(Array2::from_elem((2, 1), 1.0))).unwrap();
    let ab = NetworkInput::concat(&[&a, &a]).unwrap();
    assert_eq!(ab.select(&[3, 0]).unwrap().batch_size(), 2);
}

/// `vjp` and `jvp` refuse a result beyond the float type as `forward` does: finite cotangents,
/// tangents and parameters whose derivative overflows f32.
#[test]
fn derivatives_that_overflow_are_errors_not_ok() {
    let spec = spec_of(
        "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [3]\npooling = [\"softmax\", \
            \"mean\"]\nbeta_init = \"constant(1.0)\"\n[flat]\ninput_dim = 2\n[head]\nwidths = \
            [4]\noutput_dim = 2\n",
    );
    let net = f32_net(spec).unwrap();
    let x = SetBatch::new(ndarray::array![[0.5f32, -1.0], [1.0, 2.0], [0.25, 0.75]], vec![0, 2, 3])
        .unwrap();
    let input = NetworkInput::new(vec![("a", x)], Some(Array2::from_elem((2, 2), 0.5f32))).unwrap();
    let tape = net.forward_tape(&input).unwrap();
    let overflow = |r: Result<(), Error>, what: &str| match r {
        Err(Error::Overflow(m)) => assert!(m.contains("f32"), "{what}: {m}"),
        other => panic!("{what}: {other:?}"),
    };
    let cot = Array2::from_elem((2, 2), 3e38f32);
    overflow(net.vjp(&tape, cot.view(), false).map(|_| ()), "vjp");
    overflow(net.vjp(&tape, cot.view(), true).map(|_| ()), "vjp with input gradients");
    let mut grad = vec![0.0f32; net.num_params()];
    overflow(net.vjp_accumulate(&tape, cot.view(), &mut grad, false).map(|_| ()), "vjp_accumulate");
    assert!(grad.iter().all(|&g| g == 0.0), "an error leaves the gradient as it was");
    let tangent = vec![3e38f32; net.num_params()];
    overflow(net.jvp(&tape, &tangent, None).map(|_| ()), "jvp");
    overflow(
        net.jvp_vjp_accumulate(&tape, &tangent, |_, jv, c| c.copy_from_slice(jv), &mut grad)
            .map(|_| ()),
        "jvp_vjp_accumulate",
    );
    // temperatures near f32's limit: whatever passes forward, no derivative is Ok and
    // non-finite
    let ok = Array2::from_elem((2, 2), 1.0f32);
    let mut hot = net.clone();
    let beta = hot.layout().entries().iter().find(|e| e.name.ends_with("beta")).unwrap().range();
    hot.params_mut()[beta].fill(3.4e38);
    if let Ok(tape) = hot.forward_tape(&input) {
        match hot.vjp(&tape, ok.view(), true) {
            Ok(g) => assert!(g.params.iter().all(|v| v.is_finite()), "a non-finite gradient as Ok"),
            Err(e) => assert!(matches!(e, Error::Overflow(_)), "{e}"),
        }
        match hot.jvp(&tape, &vec![1.0; hot.num_params()], None) {
            Ok(t) => assert!(t.iter().all(|v| v.is_finite()), "a non-finite tangent as Ok"),
            Err(e) => assert!(matches!(e, Error::Overflow(_)), "{e}"),
        }
    }
    // ordinary values still pass
    assert!(net.vjp(&tape, ok.view(), true).unwrap().params.iter().all(|g| g.is_finite()));
}
