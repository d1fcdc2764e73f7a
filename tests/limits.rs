//! The documented limits (docs/reliability.md): the largest real uses stay inside them, and
//! one step beyond each is a typed error naming the size, before anything is allocated.

use dme::{limits, Error, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::SeedableRng;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::train::{TrainConfig, Trainer};

const SCENARIO: &str =
    "task = \"assemble\"\nepisode_length = 512\n[agents]\ncount = 10\n[[objects]]\nshape = \"square\"\nsize = 0.1\ncount = 4\n";

#[test]
fn the_paper_scale_config_is_inside_the_limits() {
    let text = std::fs::read_to_string("configs/assembly-paper.toml").unwrap();
    let c = TrainConfig::from_toml(&text, &[]).unwrap();
    let samples = c.envs * c.steps_per_env * c.record_agents;
    assert_eq!(c.envs * c.steps_per_env, 81_920);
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
        "[[sets]]\nname = \"points\"\ninput_dim = 3\nphi = [64, 128]\npooling = [\"max\", \"softmax\"]\n[head]\nwidths = [64]\noutput_dim = 8\n",
    )
    .unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
    let points = Array2::from_shape_fn((32 * 4096, 3), |(i, j)| ((i * 3 + j) % 17) as f32 / 17.0 - 0.5);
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
    let mlp = |input: usize, hidden: Vec<usize>, out: usize| SetNetworkSpec::mlp(input, hidden, dme::Activation::Relu, out);
    let build = |s: SetNetworkSpec| SetNetwork::<f32>::new(s, &mut rand::rngs::StdRng::seed_from_u64(0)).map(|_| ());
    assert_eq!(limit_of(build(mlp(limits::MAX_WIDTH + 1, vec![], 1)).unwrap_err()), "MAX_WIDTH");
    assert_eq!(limit_of(build(mlp(1, vec![], usize::MAX)).unwrap_err()), "MAX_WIDTH");
    // 4,096 x 4,096 weights and more: widths inside the limit, parameters beyond it
    let e = build(mlp(4096, vec![4096], 4096)).unwrap_err();
    assert!(e.to_string().contains("the number of parameters is 33562624, beyond the limit of 16777216"), "{e}");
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
    refused(SCENARIO.replace("size = 0.1\ncount = 4", "size = 0.01\ncount = 257"), "objects[0].count");
    // 150 squares of 0.1 m: 1.5 m² of objects in a 0.49 m² square
    refused(SCENARIO.replace("count = 4", "count = 150"), "half the 0.7 m x 0.7 m square");
    refused(SCENARIO.replace("episode_length = 512", "episode_length = 512\nsubsteps = 4294967296"), "substeps");
    refused(SCENARIO.replace("episode_length = 512", "episode_length = 100001"), "episode_length");
    let run = std::fs::read_to_string("configs/assembly-quick.toml").unwrap();
    let e = TrainConfig::from_toml(&run, &["envs=4097".into()]).unwrap_err().to_string();
    assert!(e.contains("envs = 4097: at most 4096"), "{e}");
    let e = TrainConfig::from_toml(&run, &["envs=4096".into(), "steps_per_env=100000".into()]).unwrap_err().to_string();
    assert!(e.contains("samples per iteration: at most 16,777,216"), "{e}");
}

#[test]
fn an_overflowing_softmax_names_its_set_and_feature() {
    let spec: SetNetworkSpec =
        toml::from_str("[[sets]]\nname = \"agents\"\ninput_dim = 2\nphi = []\npooling = \"softmax\"\nbeta_init = \"constant(1e30)\"\n")
            .unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0)).unwrap();
    let x = SetBatch::new(ndarray::array![[1.0f32, 1e10], [2.0, -1e10]], vec![0, 2]).unwrap();
    let input = NetworkInput::new(vec![("agents", x.clone())], None).unwrap();
    let e = net.forward(&input).unwrap_err().to_string();
    assert!(e.contains("Softmax pooling of set \"agents\", feature 1") && e.contains("3.4028234663852886e38"), "{e}");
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
    let spec: SetNetworkSpec =
        toml::from_str("[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\nbeta_init = \"constant(1e39)\"\n")
            .unwrap();
    let e = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0)).err().unwrap().to_string();
    assert!(e.contains("a.beta") && e.contains("f32"), "{e}");
}
