//! Transfer to other swarm sizes: the mean-over-pairs reward, transfer grids and their errors,
//! a tiny experiment's grid against another's, and training on counts drawn per episode.

use dme_suite::fixtures::tmp;
use std::path::Path;
use swarm_bench::experiment::{
    cell_config, read_transfer_csv, run_experiment, run_transfer, Experiment, ExperimentOptions,
    ExperimentParams, Shard,
};
use swarm_bench::sim::scenario::{PairReward, Scenario};
use swarm_bench::sim::task::Task;
use swarm_bench::sim::world::{ObjectShape, ObjectSpec, ObjectState, Pose};
use swarm_bench::train::{evaluate, EvalPolicy, RunDir};

/// A run of a few seconds.
const BASE: &str = include_str!("fixtures/tiny-assembly.toml");

const GRID: &str =
    "[transfer]\npolicies = [\"mean/max\"]\nagents = [2, 4]\nobjects = [1, 3]\nepisodes = 2\n";

/// An experiment of `policies` (TOML) over seeds 1 and 2 with `extra` appended, runs in
/// `dir/<name>`.
fn experiment_text(dir: &Path, name: &str, policies: &str, extra: &str) -> String {
    std::fs::write(dir.join("base.toml"), BASE).unwrap();
    format!(
        "name = \"{name}\"\nbase = \"{}\"\nout = \"{}\"\nseeds = [1, 2]\n[eval]\nepisodes = \
            2\n{policies}\n{extra}",
        dir.join("base.toml").display(),
        dir.join(name).display()
    )
}

const MEAN_MAX: &str = "[[policies]]\nname = \"mean/max\"\n";

#[test]
fn mean_over_pairs_divides_the_assembly_reward_by_the_pairs() {
    let text = |task: &str, reward: &str| {
        format!(
            "task = \"{task}\"\n{reward}\n[agents]\ncount = 3\n[[objects]]\nshape = \
            \"square\"\nsize = 0.1\ncount = 4\n"
        )
    };
    let sum = Scenario::from_toml(&text("assemble", "")).unwrap();
    let mean = Scenario::from_toml(&text("assemble", "pair_reward = \"mean-over-pairs\"")).unwrap();
    assert_eq!((sum.pair_reward, mean.pair_reward), (PairReward::Sum, PairReward::MeanOverPairs));
    let sq = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
    let at = |x: f32, y: f32| ObjectState { pose: Pose { x, y, theta: 0.0 }, spec: sq };
    let before = [at(0.0, 0.0), at(0.3, 0.0), at(0.0, 0.3), at(0.2, 0.2)];
    let after = [at(0.05, 0.0), at(0.25, 0.0), at(0.0, 0.25), at(0.15, 0.15)];
    let r = Task::Assemble.reward(&before, &after);
    assert!(r > 0.0);
    assert_eq!(sum.reward(&before, &after), r);
    // 4 objects have 6 pairs
    assert_eq!(mean.reward(&before, &after), r / 6.0);
    assert_eq!(
        mean.reward(&before[..2], &after[..2]),
        Task::Assemble.reward(&before[..2], &after[..2])
    );
    assert_eq!(mean.reward(&before[..1], &after[..1]), 0.0);
    // the default writes no key, so the configs of earlier runs stay as they were
    assert!(!toml::to_string(&sum).unwrap().contains("pair_reward"));
    assert!(toml::to_string(&mean).unwrap().contains("pair_reward = \"mean-over-pairs\""));
    let e = Scenario::from_toml(&text("push", "pair_reward = \"mean-over-pairs\""))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pair_reward") && e.contains("only the assemble and segregate tasks"),
        "{e}"
    );
    let e =
        Scenario::from_toml(&text("assemble", "pair_reward = \"median\"")).unwrap_err().to_string();
    assert!(e.contains("unknown variant `median`"), "{e}");
}

#[test]
fn transfer_grids_outside_the_scenario_limits_name_the_key() {
    let dir = tmp("bad");
    let check = |policies: &str, grid: &str| {
        ExperimentParams::from_toml(&experiment_text(&dir, "x", policies, grid))
            .and_then(|p| p.check())
    };
    let refused = |grid: &str| check(MEAN_MAX, grid).expect_err("refused").to_string();
    let grid = |agents: &str, objects: &str| {
        format!("[transfer]\npolicies = [\"mean/max\"]\nagents = {agents}\nobjects = {objects}\n")
    };
    assert!(check(MEAN_MAX, &grid("[2, 4]", "[0, 3]")).is_ok());
    for (g, key, why) in [
        (grid("[0, 4]", "[2]"), "transfer.agents", "0 is outside the scenario limits 1..=512"),
        (grid("[513]", "[2]"), "transfer.agents", "513 is outside the scenario limits 1..=512"),
        (grid("[]", "[2]"), "transfer.agents", "at least one count"),
        (grid("[4, 4]", "[2]"), "transfer.agents", "4 appears twice"),
        (grid("[4]", "[257]"), "transfer.objects", "257 is outside the scenario limits 0..=256"),
        // 0.1 m squares: 30 of them cover more than half the placement square
        (grid("[4]", "[2, 30]"), "transfer.objects", "30 objects"),
        (grid("[4]", "[]"), "transfer.objects", "at least one count"),
        (format!("{}episodes = 0\n", grid("[4]", "[2]")), "transfer.episodes", "at least 1"),
        (
            "[transfer]\npolicies = [\"max/max\"]\nagents = [4]\nobjects = [2]\n".to_string(),
            "transfer.policies",
            "not one of the experiment's",
        ),
        (
            "[transfer]\npolicies = []\nagents = [4]\nobjects = [2]\n".to_string(),
            "transfer.policies",
            "at least one",
        ),
    ] {
        let e = refused(&g);
        assert!(e.contains(key) && e.contains(why), "{g}: {e}");
    }
    let e = refused(&format!("{}colour = 1\n", grid("[4]", "[2]")));
    assert!(e.contains("unknown field `colour`"), "{e}");
    let e = check(
        "[[policies]]\nname = \"mlp\"\n",
        "[transfer]\npolicies = [\"mlp\"]\nagents = [4]\nobjects = [2]\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("transfer.policies") && e.contains("MLP"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn transfer_evaluates_every_finished_run_in_every_cell_and_compares_grids() {
    let dir = tmp("grid");
    let file = dir.join("fixed.toml");
    std::fs::write(&file, experiment_text(&dir, "fixed", MEAN_MAX, GRID)).unwrap();
    let fixed = Experiment::load(&file).unwrap();
    run_experiment(
        &fixed,
        ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false },
    )
    .unwrap();
    let (files, md) = run_transfer(&fixed, &mut |_| {}).unwrap();
    assert!(
        files.iter().any(|f| f.ends_with("transfer.csv"))
            && files.iter().any(|f| f.ends_with("transfer.md"))
    );
    let rows = read_transfer_csv(&dir.join("fixed/transfer.csv")).unwrap();
    assert_eq!(rows.len(), 2 * 4, "2 seeds x 4 cells");
    // the training cell (3 agents, 2 objects) is not in this grid: none is marked
    assert!(
        md.contains("Trained with 3 agents and 2 objects") && !md.contains("training cell"),
        "{md}"
    );
    // each row is the plain evaluation of that run in that cell, and the random policy's
    // episodes are the same for every run
    let run = RunDir::new(dir.join("fixed/mean-max/seed-2")).load().unwrap();
    let cfg = cell_config(&run.config, 4, 3, PairReward::MeanOverPairs).unwrap();
    let want = evaluate(&cfg, EvalPolicy::Deterministic(&run.policy), 2, 2000).unwrap();
    let got = rows.iter().find(|r| r.seed == 2 && r.agents == 4 && r.objects == 3).unwrap();
    assert_eq!(
        (got.return_mean, got.pair_distance),
        (want.mean_return, want.mean_final_pair_distance.unwrap())
    );
    let random = |r: &swarm_bench::experiment::TransferRow| {
        (r.random_return.to_bits(), r.random_pair_distance.to_bits())
    };
    for r in &rows {
        let other = rows
            .iter()
            .find(|q| q.seed != r.seed && q.agents == r.agents && q.objects == r.objects)
            .unwrap();
        assert_eq!(random(r), random(other));
    }
    // one object has no pairs: no reward at all, and no pair distance
    assert!(rows
        .iter()
        .filter(|r| r.objects == 1)
        .all(|r| r.return_mean == 0.0 && r.random_return == 0.0 && r.pair_distance.is_nan()));
    // the same grid again gives the same file
    let before = std::fs::read(dir.join("fixed/transfer.csv")).unwrap();
    run_transfer(&fixed, &mut |_| {}).unwrap();
    assert_eq!(before, std::fs::read(dir.join("fixed/transfer.csv")).unwrap());
    // a run whose policy files are gone (as in a clone) keeps its rows of the file, so the
    // grid is the same; with its random policy's results not this grid's, it is left out
    let seed_1 = dir.join("fixed/mean-max/seed-1");
    std::fs::remove_file(seed_1.join("policy.safetensors")).unwrap();
    let _ = std::fs::remove_dir_all(seed_1.join("checkpoint"));
    let mut lines = Vec::new();
    run_transfer(&fixed, &mut |l| lines.push(l.to_string())).unwrap();
    assert_eq!(before, std::fs::read(dir.join("fixed/transfer.csv")).unwrap());
    assert!(lines.iter().any(|l| l.contains("seed 1: 4 cells kept")), "{lines:?}");
    let mut tampered = read_transfer_csv(&dir.join("fixed/transfer.csv")).unwrap();
    tampered[0].random_return += 0.5;
    let mut w = csv::Writer::from_path(dir.join("fixed/transfer.csv")).unwrap();
    tampered.iter().for_each(|r| w.serialize(r).unwrap());
    w.flush().unwrap();
    drop(w);
    let (_, md) = run_transfer(&fixed, &mut |_| {}).unwrap();
    assert!(md.contains("mean/max seed 1 (no policy file"), "{md}");
    assert_eq!(read_transfer_csv(&dir.join("fixed/transfer.csv")).unwrap().len(), 4);
    std::fs::write(dir.join("fixed/transfer.csv"), &before).unwrap();

    // another experiment of the same policy trained with the agent count drawn per episode,
    // against the first cell by cell; with the training counts drawn there is no training cell
    let against = format!(
        "against = {{ results = \"{}\", policy = \"mean/max\" }}\n",
        dir.join("fixed").display()
    );
    let variable = experiment_text(&dir, "variable", MEAN_MAX, &format!("{GRID}{against}"))
        .replace("seeds = [1, 2]", "seeds = [1, 2]\nset = [\"env.scenario.agents.count=[1, 4]\"]");
    std::fs::write(dir.join("variable.toml"), variable).unwrap();
    let variable = Experiment::load(&dir.join("variable.toml")).unwrap();
    run_experiment(
        &variable,
        ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false },
    )
    .unwrap();
    let (files, md) = run_transfer(&variable, &mut |_| {}).unwrap();
    assert!(
        md.contains("Trained on counts drawn per episode")
            && md.contains("Against")
            && md.contains("Of 4 cells"),
        "{md}"
    );
    let theirs = read_transfer_csv(&dir.join("variable/transfer.csv")).unwrap();
    // the same episodes: the random policy's results agree cell by cell
    for r in &theirs {
        let f = rows.iter().find(|q| q.agents == r.agents && q.objects == r.objects).unwrap();
        assert_eq!(random(r), random(f));
    }
    assert!(
        files.iter().any(|f| f.ends_with("transfer-mean-max-return-difference.svg")),
        "{files:?}"
    );
    // the two experiments' learning curves in one figure
    let beside = swarm_bench::experiment::curves_beside(
        [&variable, &fixed],
        ["variable", "fixed"],
        &["mean/max"],
        "beside",
    )
    .unwrap();
    assert_eq!(beside.len(), 2, "return and pair distance");
    let svg = std::fs::read_to_string(dir.join("variable/beside-return-vs-env-steps.svg")).unwrap();
    assert!(
        svg.contains("mean/max variable (2 seeds)") && svg.contains("mean/max fixed (2 seeds)"),
        "{svg}"
    );
    // a grid of other episodes than the one it is compared with is refused by key
    let other = experiment_text(
        &dir,
        "other",
        MEAN_MAX,
        &format!("{}{against}", GRID.replace("episodes = 2", "episodes = 1")),
    );
    std::fs::write(dir.join("other.toml"), other).unwrap();
    let other = Experiment::load(&dir.join("other.toml")).unwrap();
    run_experiment(
        &other,
        ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false },
    )
    .unwrap();
    let e = run_transfer(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("transfer.against") && e.contains("other episodes than 1"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A tiny segregation experiment: two `[[objects]]` groups (one per type) share each column's
/// count, the rows carry the within-group spread and the distance between the groups against
/// the random policy's, and the report has the segregation table and the temperatures.
#[test]
fn segregation_grids_split_the_objects_between_the_types() {
    let dir = tmp("segregation");
    let two_types = BASE
        .replace(
            "task = \"assemble\"",
            "task = \"segregate\"\npair_reward = \
        \"mean-over-pairs\"",
        )
        .replace(
            "[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.1\ncount = 2",
            "[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.08\ncount = \
            2\n[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.08\nkind = 1\ncount = 2",
        );
    assert!(two_types.contains("kind = 1") && two_types.contains("segregate"));
    let grid = "[transfer]\npolicies = [\"softmax/softmax\"]\nagents = [2, 4]\nobjects = [2, \
        6]\nepisodes = 2\n";
    let text = experiment_text(&dir, "sort", "[[policies]]\nname = \"softmax/softmax\"\n", grid)
        .replace("seeds = [1, 2]", "seeds = [1, 2]\nset = [\"beta_snapshots=[1, 2]\"]");
    // experiment_text wrote the assembly base: the segregation one replaces it
    std::fs::write(dir.join("base.toml"), &two_types).unwrap();
    let file = dir.join("sort.toml");
    std::fs::write(&file, &text).unwrap();
    let sort = Experiment::load(&file).unwrap();
    // an odd count cannot be split between two types
    let odd = ExperimentParams::from_toml(&text.replace("objects = [2, 6]", "objects = [2, 5]"))
        .and_then(|p| p.check());
    let e = odd.expect_err("refused").to_string();
    assert!(
        e.contains("transfer.objects") && e.contains("5 objects") && e.contains("evenly"),
        "{e}"
    );

    run_experiment(
        &sort,
        ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false },
    )
    .unwrap();
    let (_, md) = run_transfer(&sort, &mut |_| {}).unwrap();
    let rows = read_transfer_csv(&dir.join("sort/transfer.csv")).unwrap();
    assert_eq!(rows.len(), 2 * 4);
    assert!(rows.iter().all(|r| r.spread.is_some()
        && r.random_spread.is_some()
        && r.between.is_some()
        && r.random_between.is_some()));
    // the training cell counts the objects of both types
    assert!(md.contains("Trained with 3 agents and 4 objects"), "{md}");
    assert!(
        md.contains("within-group spread over the random policy's")
            && md.contains("between the group means"),
        "{md}"
    );
    assert!(md.contains("the original code's"), "{md}");
    // each cell is the plain evaluation of a config whose two groups hold half the objects each
    let run = RunDir::new(dir.join("sort/softmax-softmax/seed-1")).load().unwrap();
    let cfg = cell_config(&run.config, 4, 6, PairReward::MeanOverPairs).unwrap();
    let groups: Vec<_> =
        cfg.env().scenario.as_ref().unwrap().objects.iter().map(|o| (o.kind, o.count)).collect();
    assert_eq!(
        groups,
        [
            (0, swarm_bench::sim::scenario::Count::Fixed(3)),
            (1, swarm_bench::sim::scenario::Count::Fixed(3))
        ]
    );
    let want = evaluate(&cfg, EvalPolicy::Deterministic(&run.policy), 2, 2000).unwrap();
    let got = rows.iter().find(|r| r.seed == 1 && r.agents == 4 && r.objects == 6).unwrap();
    assert_eq!(
        (got.return_mean, got.spread, got.between),
        (
            want.mean_return,
            want.mean_final_within_group_spread,
            want.mean_final_between_group_distance
        )
    );

    let (_, summary) = swarm_bench::experiment::write_report(&sort).unwrap();
    assert!(
        summary.contains("| softmax/softmax | 2/2 |") && summary.contains("within-group spread"),
        "{summary}"
    );
    assert!(summary.contains("looser type's final spread over the tighter type's"), "{summary}");
    assert!(
        summary.contains("## softmax/softmax: softmax temperatures (2 seeds)")
            && summary.contains("| value | objects |"),
        "{summary}"
    );
    assert!(summary.contains("value / policy"), "{summary}");
    std::fs::remove_dir_all(dir).unwrap();
}
