//! The episode page holds the episode: its data decodes to the trajectory the simulator plays
//! (positions and angles within the stated quantisation), and its inspection numbers equal an
//! independent computation from phi's outputs and beta (softmax weights, arg-max and arg-min by
//! brute force) for every pooling. Plus the limits and the errors.

use dme::testing::reference_shares;
use dme::Pooling;
use dme_suite::fixtures::tmp;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::observe::Observer;
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::sim::scripted::ScriptedPolicy;
use swarm_bench::train::{RunDir, SwarmActor, TrainConfig, Trainer};
use swarm_bench::viz::page::{self, PageError, ANGLE_STEP, DISTANCE_STEP, POSITION_STEP};
use swarm_bench::viz::render::Actor;

const FIXTURE: &str = "results/assembly/mean-max/seed-102";

fn angle_gap(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::TAU);
    d.min(std::f32::consts::TAU - d)
}

#[test]
fn the_page_decodes_to_the_simulated_trajectory() {
    let run = RunDir::new(FIXTURE).load().unwrap();
    let scenario = run.config.scenario().unwrap().clone();
    let actor = SwarmActor::new(&run.config, run.policy.clone()).unwrap();
    let rec = page::record(&scenario, Actor::Trained(Box::new(actor)), 5, 512, "fixture").unwrap();
    let html = page::page_html(&scenario, 5, &[rec]).unwrap();
    assert!(html.len() < 2 << 20, "the 512-step page is {} bytes", html.len());
    let back = page::read_page(&html).unwrap();
    let ep = &back.runs[0].1;
    // an independent play of the same episode
    let mut env = Env::new(&scenario, 5).unwrap();
    let mut actor = SwarmActor::new(&run.config, run.policy).unwrap();
    assert_eq!(ep.frames.len(), 513);
    for t in 0..=512 {
        let w = env.world();
        let truth = w.agents().iter().map(|a| a.pose).chain(w.objects().iter().map(|o| o.pose));
        for (b, (p, q)) in truth.zip(&ep.frames[t]).enumerate() {
            let tol = POSITION_STEP / 2.0 + 1e-6;
            assert!((p.x - q.x).abs() <= tol && (p.y - q.y).abs() <= tol, "step {t} body {b}");
            assert!(angle_gap(p.theta, q.theta) <= ANGLE_STEP / 2.0 + 1e-5, "step {t} body {b}");
        }
        if t < 512 {
            let a = actor.act(env.world()).unwrap();
            let out = env.advance(&a).unwrap();
            assert_eq!(out.reward, ep.rewards[t]);
            assert_eq!(out.metrics.mean_pairwise_distance, ep.metric[t + 1]);
            assert_eq!(ep.inspection.as_ref().unwrap().actions[t * 10..t * 10 + 10], a[..]);
        }
    }
    assert_eq!(back.scene.agents, 10);
    assert_eq!(back.runs[0].0.sets[1].poolings, ["max"]);
}

/// A fresh (untrained) policy with every pooling on both sets, in the fixture's scenario with a
/// sensing range, noise and drops: its page's inspection against brute force.
#[test]
fn inspection_numbers_equal_brute_force_for_every_pooling() {
    let all = r#"["mean", "max", "softmax", "sum", "min"]"#;
    let text = std::fs::read_to_string("tests/fixtures/tiny-assembly.toml").unwrap().replace(
        "[network]\n",
        &format!("[network]\nagents_pooling = {all}\nobjects_pooling = {all}\n"),
    )
        + "[env.scenario.sensing]\nrange = 0.6\ndistance_noise = 0.01\nbearing_noise = 0.05\n"
        + "drop = 0.1\n";
    let text = text.replace("count = 3", "count = 6");
    let config = TrainConfig::from_toml(&text, &[]).unwrap();
    let trainer = Trainer::new(config.clone()).unwrap();
    let policy = trainer.policy().clone();
    let scenario = config.scenario().unwrap().clone();
    let actor = SwarmActor::new(&config, policy.clone()).unwrap();
    let rec = page::record(&scenario, Actor::Trained(Box::new(actor)), 3, 20, "all").unwrap();
    let back = page::read_page(&page::page_html(&scenario, 3, &[rec]).unwrap()).unwrap();
    let (info, ep) = &back.runs[0];
    assert_eq!(info.sets[0].poolings, ["mean", "max", "softmax", "sum", "min"]);
    let ins = ep.inspection.as_ref().unwrap();
    // replay: the observations the policy acted on, through phi, pooled the long way
    let mut env = Env::new(&scenario, 3).unwrap();
    let mut observer = Observer::new(scenario.observe_config().unwrap());
    let mut replay = SwarmActor::new(&config, policy.clone()).unwrap();
    let net = policy.net();
    let mut checked = [0usize; 5];
    for t in 0..20 {
        let w = env.world();
        let sets = observer.observe(w.agents(), w.objects()).unwrap();
        let sources = observer.sources();
        let obs = policy.normalize(&sets).unwrap();
        for (s, name) in ["agents", "objects"].iter().enumerate() {
            let phi = net.phi(&obs, name).unwrap();
            let beta: Vec<f32> =
                net.param(&format!("{name}.beta")).unwrap().iter().copied().collect();
            for i in 0..6 {
                let h = phi.set(i);
                let view = &ins.views[t * 6 + i].sets[s];
                assert_eq!(view.len(), h.nrows(), "step {t} agent {i} set {name}");
                let r0 = phi.offsets()[i];
                for (e, sensed) in view.iter().enumerate() {
                    let src = if s == 0 { sources.0 } else { sources.1 };
                    assert_eq!(sensed.body, src[r0 + e]);
                    let row = sets.sets()[s].set(i).row(e).to_vec();
                    assert!((sensed.distance - row[0]).abs() <= DISTANCE_STEP / 2.0 + 1e-6);
                    let bearing = sensed.bearing.unwrap();
                    assert!(angle_gap(bearing, row[1].atan2(row[2])) <= ANGLE_STEP / 2.0 + 1e-5);
                }
                for (k, p) in
                    [Pooling::Mean, Pooling::Max, Pooling::Softmax, Pooling::Sum, Pooling::Min]
                        .into_iter()
                        .enumerate()
                {
                    let n = h.nrows();
                    let h64 = h.mapv(|v| v as f64);
                    let beta64: Vec<f64> = beta.iter().map(|&b| b as f64).collect();
                    let want = reference_shares(p, h64.view(), &beta64);
                    for (e, sensed) in view.iter().enumerate() {
                        let got = sensed.shares[k] as f64;
                        assert!((got - want[e]).abs() <= 0.5 / 255.0 + 1e-6, "{p:?} step {t}");
                    }
                    checked[k] += n;
                }
            }
        }
        let a = replay.act(env.world()).unwrap();
        assert_eq!(ins.actions[t * 6..t * 6 + 6], a[..]);
        env.advance(&a).unwrap();
    }
    assert!(checked.iter().all(|&c| c > 100), "{checked:?}");
}

#[test]
fn big_swarms_leave_inspection_out_and_stay_under_the_limit() {
    let s = Scenario::from_toml(
        "task = \"push\"\n[agents]\ncount = 512\n[[objects]]\nshape = \"square\"\nsize = 0.1\n\
         count = 4\n",
    )
    .unwrap();
    let rec = page::record(&s, Actor::Scripted(ScriptedPolicy::Random), 1, 512, "random").unwrap();
    assert!(rec.episode.inspection.is_none());
    let html = page::page_html(&s, 1, &[rec]).unwrap();
    assert!(html.len() < page::MAX_PAGE_BYTES, "{} bytes", html.len());
    let back = page::read_page(&html).unwrap();
    assert!(back.scene.notice.unwrap().contains("at most 32 agents"));
    std::fs::create_dir_all("target/browser").unwrap();
    std::fs::write("target/browser/512-agents.html", html).unwrap();
}

#[test]
fn errors_are_clear() {
    let s =
        Scenario::from_toml("task = \"push\"\nepisode_length = 30\n[agents]\ncount = 2\n").unwrap();
    let scripted = || Actor::Scripted(ScriptedPolicy::Random);
    let e = page::record(&s, scripted(), 0, 0, "x").unwrap_err();
    assert!(matches!(e, PageError::NoSteps), "{e}");
    let e = page::record(&s, scripted(), 0, 31, "x").unwrap_err().to_string();
    assert!(e.contains("a page shows one episode, at most its 30 steps"), "{e}");
    let other =
        Scenario::from_toml("task = \"push\"\nepisode_length = 30\n[agents]\ncount = 3\n").unwrap();
    let e = page::same_scenario(&s, &other).unwrap_err().to_string();
    assert!(e.contains("differ at `agents.count`"), "{e}");
    page::same_scenario(&s, &s.clone()).unwrap();
    // damaged pages: no data, bad JSON, truncated episode data
    let rec = page::record(&s, scripted(), 0, 5, "x").unwrap();
    for runs in [vec![], vec![rec.clone(); 3]] {
        let e = page::page_html(&s, 0, &runs).unwrap_err().to_string();
        assert!(e.contains(&format!("one run, or two to compare (got {})", runs.len())), "{e}");
    }
    let html = page::page_html(&s, 0, &[rec]).unwrap();
    assert!(page::read_page("<html></html>").unwrap_err().to_string().contains("no episode data"));
    let cut = html.replacen("\"data\":\"", "\"data\":\"eJ", 1);
    assert!(matches!(page::read_page(&cut), Err(PageError::Damaged(_))));
    let bytes = page::encode(&page::read_page(&html).unwrap().runs[0].1).unwrap();
    for n in [0, 3, 10, bytes.len() / 2, bytes.len() - 1] {
        assert!(matches!(page::decode(&bytes[..n]), Err(PageError::Damaged(_))), "cut at {n}");
    }
    // a run folder without a policy
    let dir = tmp("viewer-no-policy");
    std::fs::copy(format!("{FIXTURE}/config.toml"), dir.join("config.toml")).unwrap();
    let out = std::process::Command::new(dme_suite::fixtures::swarm_bench_bin())
        .args(["render", "--format", "html", "--out"])
        .arg(dir.join("episode.html"))
        .arg("--run")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no policy here (expected policy.safetensors or checkpoint/)"), "{err}");
    assert!(!dir.join("episode.html").exists());
    // two runs of different scenarios on one page
    let out = std::process::Command::new(dme_suite::fixtures::swarm_bench_bin())
        .args(["render", "--format", "html", "--run", FIXTURE, "--out"])
        .arg(dir.join("compare.html"))
        .args(["--compare", "results/push/mean-max/seed-103"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the runs' scenarios differ at `episode_length`"), "{err}");
}
