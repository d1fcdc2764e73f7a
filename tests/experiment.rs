//! The experiment runner on a tiny experiment (2 policies x 2 seeds of a few seconds): shards
//! and jobs give the same results as one plain run, finished runs are skipped, stopped ones
//! resume, bad files, shards and foreign or locked run folders are refused, and the report
//! names a run it cannot read instead of failing.

use dme_suite::fixtures::tmp;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use swarm_bench::experiment::{
    run_experiment, status, write_report, Experiment, ExperimentError, ExperimentOptions,
    ExperimentParams, Shard,
};

/// A run of a few seconds.
const BASE: &str = include_str!("fixtures/tiny-assembly.toml");

/// An experiment file in `dir` whose runs go to `dir/<out>`.
fn experiment(dir: &Path, name: &str, out: &str, extra: &str) -> PathBuf {
    std::fs::write(dir.join("base.toml"), BASE).unwrap();
    let text = format!(
        "name = \"{name}\"\nbase = \"{}\"\nout = \"{}\"\nseeds = [1, 2]\n{extra}\n[eval]\nepisodes \
            = 2\n\n[[policies]]\nname = \"mean/max\"\n\n[[policies]]\nname = \"free-std\"\nset = \
            [\"network.log_std=free\"]\n",
        dir.join("base.toml").display(),
        dir.join(out).display()
    );
    let file = dir.join(format!("{name}-{out}.toml"));
    std::fs::write(&file, text).unwrap();
    file
}

fn options(shard: Shard, jobs: usize) -> ExperimentOptions<'static> {
    ExperimentOptions { shard, jobs, stop: None, verbose: false }
}

/// results.csv without its timing column.
fn results_without_timing(out: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let t = header.iter().position(|h| h == "wall_time_s").expect("a timing column");
    let mut rows =
        vec![header.iter().filter(|&h| h != "wall_time_s").map(String::from).collect::<Vec<_>>()];
    for rec in r.records() {
        let rec = rec.unwrap();
        rows.push(
            rec.iter().enumerate().filter(|&(k, _)| k != t).map(|(_, v)| v.to_string()).collect(),
        );
    }
    rows
}

#[test]
fn shards_and_jobs_give_the_results_of_one_plain_run() {
    let dir = tmp("shards");
    let sharded = Experiment::load(&experiment(&dir, "tiny", "sharded", "")).unwrap();
    assert_eq!(sharded.runs.len(), 4);
    for i in 0..3 {
        let s = run_experiment(&sharded, options(Shard { index: i, count: 3 }, 1)).unwrap();
        assert_eq!(s.finished, [2, 1, 1][i], "shard {i} of 3 runs indices {i}, {i}+3, ...");
    }
    write_report(&sharded).unwrap();
    let plain = Experiment::load(&experiment(&dir, "tiny", "plain", "")).unwrap();
    let s = run_experiment(&plain, options(Shard::ALL, 2)).unwrap();
    assert_eq!((s.runs, s.finished, s.skipped), (4, 4, 0));
    let (files, summary) = write_report(&plain).unwrap();
    assert!(
        files.iter().any(|f| f.ends_with("summary.md")) && summary.contains("| mean/max | 2/2 |"),
        "{summary}"
    );
    assert!(files.iter().any(|f| f.ends_with("return-vs-env-steps.svg")), "{files:?}");
    let (a, b) =
        (results_without_timing(&dir.join("sharded")), results_without_timing(&dir.join("plain")));
    assert_eq!(a.len(), 5, "a header and four runs");
    assert!(a[1].iter().any(|v| v == "done"));
    assert_eq!(a, b, "sharded and with 2 jobs: the same results in every column but timing");
    // finished runs are skipped
    let again = run_experiment(&plain, options(Shard::ALL, 1)).unwrap();
    assert_eq!((again.finished, again.skipped), (0, 4));
    // a run resumed on a machine with another instruction set is flagged in the report
    let meta_path = plain.runs[1].dir.file("metadata.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
    let mut other = meta["sessions"][0].clone();
    other["instruction_set"] = "elsewhere".into();
    meta["sessions"].as_array_mut().unwrap().push(other);
    std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
    let (_, summary) = write_report(&plain).unwrap();
    assert!(summary.contains("Mixed instruction sets"), "{summary}");
    let rows = results_without_timing(&dir.join("plain"));
    let isa = rows[0].iter().position(|h| h == "instruction_set").unwrap();
    assert!(
        rows[2][isa].contains("elsewhere+") || rows[2][isa].contains("+elsewhere"),
        "{:?}",
        rows[2]
    );
    // a run that was never started is marked missing
    std::fs::remove_dir_all(&plain.runs[3].dir).unwrap();
    let (_, summary) = write_report(&plain).unwrap();
    assert!(summary.contains("Not finished: free-std seed 2 (missing)."), "{summary}");
    // neighbouring seeds of one state are named as a range
    std::fs::remove_dir_all(&plain.runs[2].dir).unwrap();
    let (_, summary) = write_report(&plain).unwrap();
    assert!(summary.contains("Not finished: free-std seeds 1-2 (missing)."), "{summary}");
    // a partial run whose checkpoint another swarm-bench wrote is named, and the report goes on
    let old = &plain.runs[1].dir;
    for f in ["eval.json", "policy.safetensors", "value.safetensors"] {
        std::fs::remove_file(old.file(f)).unwrap();
    }
    let state = old.file("checkpoint/state.bin");
    let mut bytes = std::fs::read(&state).unwrap();
    bytes[0] = 6;
    std::fs::write(&state, bytes).unwrap();
    let (_, summary) = write_report(&plain).unwrap();
    assert!(
        summary.contains("mean/max seed 2 (unreadable: ")
            && summary.contains("an older swarm-bench"),
        "{summary}"
    );
    assert!(summary.contains("| mean/max | 1/2 |"), "the other seed still counts: {summary}");
    let rows = results_without_timing(&dir.join("plain"));
    let col = rows[0].iter().position(|h| h == "status").unwrap();
    assert_eq!(rows[2][col], "unreadable", "{:?}", rows[2]);
    assert!(status(&plain).unwrap().contains("an older swarm-bench"));
    let e = run_experiment(&plain, options(Shard::ALL, 1)).unwrap_err().to_string();
    assert!(e.contains("an older swarm-bench") && e.contains("resume it with that version"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_stopped_experiment_resumes_and_ends_as_an_uninterrupted_one() {
    let dir = tmp("resume");
    // enough iterations that the stop lands inside a run however the threads are scheduled
    let e = Experiment::load(&experiment(&dir, "tiny", "stopped", "iterations = 12")).unwrap();
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            // stop once the first run has written its first checkpoint
            while !e.runs[0].dir.file("checkpoint/state.bin").exists() {
                std::thread::yield_now();
            }
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        });
        let r = run_experiment(
            &e,
            ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: Some(&stop), verbose: false },
        )
        .unwrap();
        // on a loaded machine the first run may still end before the flag is seen; never all four
        assert!(r.interrupted && r.finished < 4, "{r:?}");
        let st = status(&e).unwrap();
        assert!(st.contains(&format!("{} of 4 runs done", r.finished)), "{st}");
        if r.finished == 0 {
            assert!(st.contains("iteration"), "{st}");
        }
    });
    let done = run_experiment(&e, options(Shard::ALL, 1)).unwrap();
    assert!(!done.interrupted && done.finished == 4, "{done:?}");
    let reference =
        Experiment::load(&experiment(&dir, "tiny", "straight", "iterations = 12")).unwrap();
    run_experiment(&reference, options(Shard::ALL, 1)).unwrap();
    write_report(&e).unwrap();
    write_report(&reference).unwrap();
    assert_eq!(
        results_without_timing(&dir.join("stopped")),
        results_without_timing(&dir.join("straight"))
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_experiment_files_name_the_key() {
    let dir = tmp("bad");
    std::fs::write(dir.join("base.toml"), BASE).unwrap();
    let base = dir.join("base.toml").display().to_string();
    let parse = |extra: &str, policies: &str| {
        let text = format!("name = \"x\"\nbase = \"{base}\"\nseeds = [1]\n{extra}\n{policies}");
        ExperimentParams::from_toml(&text).and_then(|p| p.check()).expect_err("refused").to_string()
    };
    let mean_max = "[[policies]]\nname = \"mean/max\"\n";
    let e = parse("colour = 3", mean_max);
    assert!(e.contains("unknown field `colour`"), "{e}");
    let e = parse("", "[[policies]]\nname = \"mean/max\"\nsett = []\n");
    assert!(e.contains("unknown field `sett`"), "{e}");
    let e = parse("", "[[policies]]\nname = \"median/max\"\n");
    assert!(
        e.contains(
            "policies[0].name: \"median/max\": unknown pooling \"median\" (known: mean, \
        max, softmax, sum)"
        ),
        "{e}"
    );
    let e = parse("", "[[policies]]\nname = \"mean/mean/batch-divisor\"\n");
    assert!(
        e.contains(
            "policies[0].name: \"mean/mean/batch-divisor\": unknown variant \"batch-divisor\" \
                (known: batch-divisor-mean, raw-object-rows)"
        ),
        "{e}"
    );
    let e = parse("", "[[policies]]\nname = \"mean/max/raw-object-rows\"\n");
    assert!(
        e.contains("policies[0] (mean/max/raw-object-rows), seed 1")
            && e.contains("network.objects_pooling = \"softmax\""),
        "{e}"
    );
    let e = parse("", "[[policies]]\nname = \"median\"\n");
    assert!(e.contains("unknown policy \"median\""), "{e}");
    let e = parse("set = [\"trpo.max_kll=0.1\"]", mean_max);
    assert!(e.contains("max_kll"), "{e}");
    let e = parse("iterations = 0", mean_max);
    assert!(e.contains("iterations: must be at least 1"), "{e}");
    let e = parse("", "");
    assert!(e.contains("policies"), "{e}");
    let e = parse(
        "",
        "[[policies]]\nname = \"mean/max\"\n[[policies]]\nname = \"mean-max\"\nset = []\n",
    );
    assert!(e.contains("appears twice"), "{e}");
    let e = parse("", "[[policies]]\nname = \"mean/max\"\nseeds = [4, 5, 4]\n");
    assert!(e.contains("policies[0].seeds: seed 4 appears twice"), "{e}");
    let e = parse("", "[[policies]]\nname = \"mean/max\"\nseeds = []\n");
    assert!(e.contains("policies[0].seeds: at least one seed"), "{e}");
    // a policy's own seeds replace the experiment's for its runs only
    let text = format!(
        "name = \"x\"\nbase = \"{base}\"\nseeds = [1]\n[[policies]]\nname = \
        \"mean/max\"\nseeds = [7, 8]\n[[policies]]\nname = \"max/max\"\n"
    );
    let runs: Vec<(String, u64)> = ExperimentParams::from_toml(&text)
        .unwrap()
        .check()
        .unwrap()
        .runs
        .into_iter()
        .map(|r| (r.policy, r.seed))
        .collect();
    assert_eq!(runs, [("mean/max".into(), 7), ("mean/max".into(), 8), ("max/max".into(), 1)]);
    // a known name may end in a defect of the original, which its runs' configs carry
    let text = format!(
        "name = \"x\"\nbase = \"{base}\"\nseeds = [1]\n[[policies]]\nname = \
        \"max/mean/batch-divisor-mean\"\n"
    );
    let runs = ExperimentParams::from_toml(&text).unwrap().check().unwrap().runs;
    assert_eq!(
        runs[0].config.network().defect,
        swarm_bench::train::defect::Defect::BatchDivisorMean
    );
    assert!(
        runs[0].dir.path().ends_with("max-mean-batch-divisor-mean/seed-1"),
        "{}",
        runs[0].dir.path().display()
    );
    for (shard, why) in
        [("2/2", "0-based"), ("0/0", "at least 1"), ("1", "I/N"), ("a/2", "not a number")]
    {
        let e = Shard::parse(shard).expect_err("refused").to_string();
        assert!(e.contains(why), "{shard}: {e}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn run_folders_of_another_experiment_and_locked_runs_are_refused() {
    let dir = tmp("foreign");
    let first = Experiment::load(&experiment(&dir, "first", "shared", "")).unwrap();
    run_experiment(&first, options(Shard { index: 0, count: 4 }, 1)).unwrap();
    let log = std::fs::read(first.runs[0].dir.file("log.csv")).unwrap();
    let second = Experiment::load(&experiment(&dir, "second", "shared", "")).unwrap();
    let err = run_experiment(&second, options(Shard::ALL, 1)).expect_err("refused").to_string();
    assert!(err.contains("of experiment \"first\""), "{err}");
    assert_eq!(std::fs::read(first.runs[0].dir.file("log.csv")).unwrap(), log, "left untouched");
    // the same experiment with another config for its runs
    let changed = Experiment::load(&experiment(&dir, "first", "shared", "iterations = 5")).unwrap();
    let err = run_experiment(&changed, options(Shard::ALL, 1)).expect_err("refused").to_string();
    assert!(err.contains("config differs"), "{err}");
    // two writers: the lock is held by someone else
    let spec = &first.runs[1];
    std::fs::create_dir_all(&spec.dir).unwrap();
    let held = std::fs::File::create(spec.dir.file("run.lock")).unwrap();
    held.lock().unwrap();
    let err =
        run_experiment(&first, options(Shard { index: 1, count: 4 }, 1)).expect_err("refused");
    assert!(matches!(err, ExperimentError::Locked { .. }), "{err}");
    assert!(status(&first).unwrap().contains("(running)"));
    drop(held);
    // a folder holding a run that no experiment made
    let other = &first.runs[2];
    std::fs::create_dir_all(&other.dir).unwrap();
    std::fs::write(other.dir.file("log.csv"), "iteration\n").unwrap();
    let err = run_experiment(&first, options(Shard { index: 2, count: 4 }, 1))
        .expect_err("refused")
        .to_string();
    assert!(err.contains("no metadata.json"), "{err}");
    assert_eq!(std::fs::read_to_string(other.dir.file("log.csv")).unwrap(), "iteration\n");
    std::fs::remove_dir_all(dir).unwrap();
}

/// `eval.json` records the settings it was made with: after the experiment's `[eval]` changes,
/// the old evaluations are stale, neither done nor counted, until the runner makes them again.
#[test]
fn evaluations_made_with_other_settings_are_stale_until_made_again() {
    let dir = tmp("stale-eval");
    let file = experiment(&dir, "tiny", "runs", "");
    let e = Experiment::load(&file).unwrap();
    run_experiment(&e, options(Shard::ALL, 1)).unwrap();
    assert!(status(&e).unwrap().contains("4 of 4 runs done"));
    std::fs::write(
        &file,
        std::fs::read_to_string(&file).unwrap().replace("episodes = 2", "episodes = 3"),
    )
    .unwrap();
    let e3 = Experiment::load(&file).unwrap();
    let st = status(&e3).unwrap();
    assert!(
        st.contains("0 of 4 runs done") && st.contains("stale evaluation (evaluated on 2 episodes"),
        "{st}"
    );
    let (_, summary) = write_report(&e3).unwrap();
    assert!(summary.contains("| mean/max | 0/2 |"), "{summary}");
    let again = run_experiment(&e3, options(Shard::ALL, 1)).unwrap();
    assert_eq!((again.finished, again.skipped), (4, 0));
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(e3.runs[0].dir.file("eval.json")).unwrap()).unwrap();
    assert_eq!((c["episodes"].as_u64(), c["iteration"].as_u64()), (Some(3), Some(2)));
    assert!(status(&e3).unwrap().contains("4 of 4 runs done"));
    std::fs::remove_dir_all(dir).unwrap();
}

/// An `eval.json` whose return lists do not match its episodes is no evaluation: `status` and
/// `report` name the run, and `experiment run` evaluates it
/// again, as it does an evaluation made with other settings.
#[test]
fn an_evaluation_whose_returns_do_not_match_its_episodes_is_made_again() {
    let dir = tmp("short-eval");
    let e = Experiment::load(&experiment(&dir, "tiny", "runs", "")).unwrap();
    run_experiment(&e, options(Shard::ALL, 1)).unwrap();
    let path = e.runs[0].dir.file("eval.json");
    let before = std::fs::read(&path).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let edits: [(&str, Edit); 2] = [
        ("no trained returns", |c| c["trained"]["returns"] = serde_json::json!([])),
        ("three random returns", |c| c["random"]["returns"] = serde_json::json!([0.1, 0.2, 0.3])),
    ];
    for (what, edit) in edits {
        let mut c: serde_json::Value = serde_json::from_slice(&before).unwrap();
        edit(&mut c);
        std::fs::write(&path, serde_json::to_vec(&c).unwrap()).unwrap();
        let st = status(&e).unwrap();
        assert!(st.contains("3 of 4 runs done"), "{what}: {st}");
        assert!(
            st.lines().next().unwrap().contains("returns"),
            "{what}: the run is named with why: {st}"
        );
        let (_, summary) = write_report(&e).unwrap();
        assert!(summary.contains("mean/max seed 1 (stale"), "{what}: {summary}");
        let again = run_experiment(&e, options(Shard::ALL, 1)).unwrap();
        assert_eq!((again.finished, again.skipped), (1, 3), "{what}");
        assert_eq!(std::fs::read(&path).unwrap(), before, "{what}: the same evaluation as before");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// A final policy older than the checkpoint (what a crash before the final files leaves) does
/// not make a run "trained": the runner finishes the final files and evaluates the newest policy.
#[test]
fn a_final_policy_older_than_the_checkpoint_is_not_evaluated() {
    let dir = tmp("stale-final");
    let e = Experiment::load(&experiment(&dir, "tiny", "runs", "")).unwrap();
    run_experiment(&e, options(Shard::ALL, 1)).unwrap();
    let run = &e.runs[0].dir;
    let eval_before = std::fs::read(run.file("eval.json")).unwrap();
    std::fs::remove_file(run.file("eval.json")).unwrap();
    // the final policy claims iteration 1, the checkpoint is of iteration 2
    let policy = std::fs::read(run.file("policy.safetensors")).unwrap();
    let n = u64::from_le_bytes(policy[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&policy[8..8 + n])
        .unwrap()
        .replace("\"swarm_bench.iteration\":\"2\"", "\"swarm_bench.iteration\":\"1\"");
    let older =
        [&(header.len() as u64).to_le_bytes()[..], header.as_bytes(), &policy[8 + n..]].concat();
    assert_ne!(older, policy, "the final file says its iteration");
    std::fs::write(run.file("policy.safetensors"), &older).unwrap();
    let st = status(&e).unwrap();
    assert!(st.lines().next().unwrap().contains("iteration 2 of 2"), "{st}");
    let again = run_experiment(&e, options(Shard::ALL, 1)).unwrap();
    assert_eq!((again.finished, again.skipped), (1, 3));
    let params = |b: &[u8]| {
        swarm_bench::rl::policy::GaussianPolicy::<f32>::from_safetensors(b).unwrap().params()
    };
    let rewritten = std::fs::read(run.file("policy.safetensors")).unwrap();
    assert_eq!(params(&rewritten), params(&policy), "the final files are written again");
    assert_eq!(swarm_bench::train::final_iteration(run.path(), &rewritten).unwrap(), Some(2));
    assert_eq!(
        std::fs::read(run.file("eval.json")).unwrap(),
        eval_before,
        "the same evaluation as before"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// Every reproduction experiment checks at every scale from the repository's root (its configs
/// exist and every run's config checks); smoke runs each policy once, under target/smoke.
#[test]
fn the_reproduction_experiments_check_at_every_scale() {
    use swarm_bench::experiment::Scale;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for name in ["push", "assembly", "segregation"] {
        let quick = Scale::Quick.experiment(root, name).unwrap();
        let paper = Scale::Paper.experiment(root, name).unwrap();
        let smoke = Scale::Smoke.experiment(root, name).unwrap();
        assert_eq!(smoke.runs.len(), smoke.params.policies.len(), "{name}: one run per policy");
        assert!(
            smoke.out.starts_with(root.join("target/smoke")),
            "{name}: {}",
            smoke.out.display()
        );
        assert!(smoke.runs.iter().all(|r| r.config.iterations() == 1 && r.config.envs() == 2));
        let names =
            |e: &Experiment| e.params.policies.iter().map(|p| p.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&paper), names(&quick), "{name}: the paper scale runs the same policies");
        assert!(
            paper.runs[0].config.envs() * paper.runs[0].config.steps_per_env() >= 80_000,
            "{name}: the original's batch"
        );
        assert!(
            quick.out.ends_with(format!("results/{name}"))
                && paper.out.ends_with(format!("results/{name}-paper"))
        );
    }
    // the variable-size study: its smoke grid is compared with the assembly's smoke grid
    let smoke = Scale::Smoke.experiment(root, "assembly-variable").unwrap();
    let against = smoke
        .params
        .transfer
        .as_ref()
        .and_then(|t| t.against.as_ref())
        .expect("compared with the fixed-size grid");
    assert_eq!(against.results, root.join("target/smoke/assembly"));
    let quick = Scale::Quick.experiment(root, "assembly-variable").unwrap();
    assert_eq!(
        quick.params.transfer.as_ref().unwrap().against.as_ref().unwrap().results,
        root.join("results/assembly")
    );
    assert!(Scale::Paper
        .experiment(root, "assembly-variable")
        .unwrap()
        .out
        .ends_with("results/assembly-variable-paper"));
    // the committed job arrays are what `experiment slurm --portable` makes of the paper files
    for name in ["push-paper", "assembly-paper", "assembly-variable-paper", "segregation-paper"] {
        let file = format!("experiments/{name}.toml");
        let e = Experiment::load(&root.join(&file)).unwrap();
        let o = swarm_bench::experiment::SlurmOptions {
            shards: e.runs.len(),
            cpus_per_task: 2,
            time: "08:00:00".into(),
            binary: None,
            workdir: None,
        };
        let script = swarm_bench::experiment::slurm_script(&e, Path::new(&file), &o);
        let kept =
            std::fs::read_to_string(root.join(format!("experiments/slurm/{name}.slurm"))).unwrap();
        assert!(
            script == kept,
            "experiments/slurm/{name}.slurm is out of date: remake it \
            (experiments/slurm/README.md)"
        );
    }
    let e = "huge".parse::<Scale>().unwrap_err();
    assert!(e.contains("use smoke, quick or paper"), "{e}");
}
