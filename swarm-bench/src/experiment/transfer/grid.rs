//! The tables and heat maps of a transfer's rows: per cell the mean over seeds of the policy's
//! return and of its metric against the random policy's, `transfer.md`, and with `against` the
//! difference from another experiment's grid.

use super::{bad, read_transfer_csv, training_cell, transfer_params, TransferRow};
use crate::experiment::file::Experiment;
use crate::experiment::ExperimentError;
use crate::sim::scenario::PairReward;
use crate::store::write_atomic;
#[cfg(feature = "viz")]
use std::path::Path;
use std::path::PathBuf;

/// `transfer.md` and the heat maps of `rows`; `left_out` names the runs not in them.
pub(super) fn write_grids(
    experiment: &Experiment,
    rows: &[TransferRow],
    left_out: &[String],
) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    let t = transfer_params(experiment)?;
    let out = &experiment.out;
    let mut written = Vec::new();
    let against = match &t.against {
        Some(a) => {
            let path = a.results.join("transfer.csv");
            if !path.exists() {
                return Err(bad(
                    "against",
                    format!(
                        "{} does not exist: run that experiment's transfer first",
                        path.display()
                    ),
                ));
            }
            Some((a, read_transfer_csv(&path)?))
        }
        None => None,
    };
    let mut md = format!(
        "# {}: transfer\n\nThe mean action of every finished run in every cell, {} roll-outs per \
            cell (seed {}), the reward {}; the random policy on the same episodes.\n",
        experiment.params.name,
        t.episodes,
        t.seed,
        match (t.pair_reward, rows.iter().any(|r| r.spread.is_some())) {
            (PairReward::Sum, false) => "summed over object pairs",
            (PairReward::Sum, true) => "the paper's (each group's pair sum over the group's size)",
            (PairReward::MeanOverPairs, false) =>
                "averaged over object pairs (the paper's Fig. 12)",
            (PairReward::MeanOverPairs, true) =>
                "the original code's (each group's pair sum \
                averaged over its pairs)",
        }
    );
    for name in &t.policies {
        let spec = experiment.runs.iter().find(|r| &r.policy == name).expect("checked");
        let mine: Vec<&TransferRow> = rows.iter().filter(|r| &r.policy == name).collect();
        let marked = training_cell(&spec.config);
        let grid = Grid::of(&mine, &t.agents, &t.objects);
        md += &format!("\n## {name} ({})\n\n", seeds(grid.seeds));
        md += &match marked {
            Some((a, m)) => format!("Trained with {a} agents and {m} objects (the marked cell).\n"),
            None => "Trained on counts drawn per episode (no single training cell).\n".to_string(),
        };
        md +=
            &grid.section("Mean return (mean ± standard deviation over seeds)", |c| c.ret, marked);
        md += &grid.section(
            &format!(
                "Final {} over the random policy's (mean ± standard deviation over seeds; below 1 \
                    is better)",
                ratio_name(grid.segregate)
            ),
            |c| c.ratio,
            marked,
        );
        if grid.segregate {
            md += &grid.section(
                "Final distance between the group means over the random policy's (mean ± standard \
                    deviation over seeds; above 1 is better)",
                |c| c.between,
                marked,
            );
        }
        let random_rows: Vec<TransferRow> = mine
            .iter()
            .filter(|r| r.seed == mine[0].seed)
            .map(|r| TransferRow {
                return_mean: r.random_return,
                pair_distance: r.random_pair_distance,
                spread: r.random_spread,
                between: r.random_between,
                ..(*r).clone()
            })
            .collect();
        let random_grid = Grid::of(&random_rows.iter().collect::<Vec<_>>(), &t.agents, &t.objects);
        md += &random_grid.section(
            "The random policy's mean return (the same episodes; ± 0: one policy)",
            |c| c.ret,
            marked,
        );
        #[cfg(feature = "viz")]
        if grid.seeds > 0 {
            let slug = name.replace('/', "-");
            // (file, what it shows, the value of a cell)
            type Map = (&'static str, &'static str, fn(&Cell) -> f64);
            let maps: &[Map] = if grid.segregate {
                &[
                    ("return", "mean return", |c| c.ret.0),
                    ("spread-ratio", "final within-group spread / random", |c| c.ratio.0),
                    ("between-ratio", "final distance between groups / random", |c| c.between.0),
                ]
            } else {
                &[
                    ("return", "mean return", |c| c.ret.0),
                    ("distance-ratio", "final pair distance / random", |c| c.ratio.0),
                ]
            };
            for &(file, what, f) in maps {
                let path = out.join(format!("transfer-{slug}-{file}.svg"));
                let title = format!(
                    "{} {name}: {what}, mean of {}",
                    experiment.params.name,
                    seeds(grid.seeds)
                );
                grid.plot(f, marked, false, &title, &path)?;
                written.push(path);
            }
        }
        if let Some((a, theirs)) = &against {
            let other: Vec<&TransferRow> = theirs.iter().filter(|r| r.policy == a.policy).collect();
            if other.iter().any(|r| r.episodes != t.episodes) {
                return Err(bad(
                    "against",
                    format!(
                        "{} holds {:?} rows of other episodes than {}: not the same episodes",
                        a.results.display(),
                        a.policy,
                        t.episodes
                    ),
                ));
            }
            if other.is_empty() || grid.seeds == 0 {
                md += &format!(
                    "\nAgainst {} {}: no finished runs on one side yet.\n",
                    shown(&a.results).display(),
                    a.policy
                );
                continue;
            }
            let base = Grid::of(&other, &t.agents, &t.objects);
            let diff = grid.minus(&base);
            md += &format!(
                "\n### Against {} {} ({}), cell by cell on the same episodes\n\n",
                shown(&a.results).display(),
                a.policy,
                seeds(base.seeds)
            );
            md += &diff.section(
                "Mean return, this minus that (± the standard error of the difference over seeds)",
                |c| c.ret,
                None,
            );
            md += &diff.section(
                &format!(
                    "The {} ratio, this minus that (± its standard error; below 0: this policy \
                        gathers more)",
                    ratio_name(grid.segregate)
                ),
                |c| c.ratio,
                None,
            );
            md += &diff.verdict();
            #[cfg(feature = "viz")]
            {
                let slug = name.replace('/', "-");
                let path = out.join(format!("transfer-{slug}-return-difference.svg"));
                let theirs = a.results.file_name().map_or_else(
                    || a.results.display().to_string(),
                    |f| f.to_string_lossy().into_owned(),
                );
                let title = format!(
                    "{} {name} minus {theirs} {}: mean return",
                    experiment.params.name, a.policy
                );
                diff.plot(|c| c.ret.0, None, true, &title, &path)?;
                written.push(path);
            }
        }
    }
    if !left_out.is_empty() {
        md += &format!("\nLeft out (not finished, or no policy file): {}.\n", left_out.join(", "));
    }
    let md_path = out.join("transfer.md");
    write_atomic(&md_path, md.as_bytes()).map_err(|e| ExperimentError::io(&md_path, e))?;
    written.push(md_path);
    Ok((written, md))
}

/// One cell over seeds: (mean, spread) of the return, of the ratio to the random policy of
/// what the task gathers (the final pair distance; for segregation, the within-group spread),
/// and (segregation) of the ratio of the distances between the group means. The spread is the
/// sample standard deviation over seeds in a grid, the standard error of the difference in a
/// difference grid.
#[derive(Clone, Copy, Debug)]
struct Cell {
    ret: (f64, f64),
    ratio: (f64, f64),
    between: (f64, f64),
    seeds: usize,
}

struct Grid<'a> {
    agents: &'a [usize],
    objects: &'a [usize],
    cells: Vec<Vec<Option<Cell>>>,
    seeds: usize,
    /// Rows of a segregation task (they carry group metrics).
    segregate: bool,
}

/// What a grid's ratio is of, in a segregation grid or another.
fn ratio_name(segregate: bool) -> &'static str {
    if segregate {
        "within-group spread"
    } else {
        "pair distance"
    }
}

/// Mean and sample standard deviation over a cell's seeds (the cell has at least one).
fn mean_sd(v: &[f64]) -> (f64, f64) {
    crate::rl::stats::mean_std(v).unwrap_or((f64::NAN, f64::NAN))
}

impl<'a> Grid<'a> {
    fn of(rows: &[&TransferRow], agents: &'a [usize], objects: &'a [usize]) -> Grid<'a> {
        let cells = agents
            .iter()
            .map(|&a| {
                objects
                    .iter()
                    .map(|&m| {
                        let here: Vec<&&TransferRow> =
                            rows.iter().filter(|r| r.agents == a && r.objects == m).collect();
                        if here.is_empty() {
                            return None;
                        }
                        let ret: Vec<f64> = here.iter().map(|r| r.return_mean).collect();
                        let of = |t: Option<f64>, r: Option<f64>| {
                            t.zip(r).map_or(f64::NAN, |(t, r)| t / r)
                        };
                        let ratio: Vec<f64> = here
                            .iter()
                            .map(|r| match r.spread {
                                Some(_) => of(r.spread, r.random_spread),
                                None => r.pair_distance / r.random_pair_distance,
                            })
                            .collect();
                        let between: Vec<f64> =
                            here.iter().map(|r| of(r.between, r.random_between)).collect();
                        Some(Cell {
                            ret: mean_sd(&ret),
                            ratio: mean_sd(&ratio),
                            between: mean_sd(&between),
                            seeds: here.len(),
                        })
                    })
                    .collect()
            })
            .collect();
        let mut seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        let segregate = rows.iter().any(|r| r.spread.is_some());
        Grid { agents, objects, cells, seeds: seeds.len(), segregate }
    }

    /// This grid minus `base`, cell by cell; the spread is the standard error of the difference
    /// of the two means over seeds, `sqrt(sd_a² / n_a + sd_b² / n_b)`.
    fn minus(&self, base: &Grid<'_>) -> Grid<'a> {
        let se = |a: (f64, f64), na: usize, b: (f64, f64), nb: usize| {
            (a.1 * a.1 / na as f64 + b.1 * b.1 / nb as f64).sqrt()
        };
        let cells = self
            .cells
            .iter()
            .zip(&base.cells)
            .map(|(r, q)| {
                r.iter()
                    .zip(q)
                    .map(|(a, b)| match (a, b) {
                        (Some(a), Some(b)) => Some(Cell {
                            ret: (a.ret.0 - b.ret.0, se(a.ret, a.seeds, b.ret, b.seeds)),
                            ratio: (a.ratio.0 - b.ratio.0, se(a.ratio, a.seeds, b.ratio, b.seeds)),
                            between: (
                                a.between.0 - b.between.0,
                                se(a.between, a.seeds, b.between, b.seeds),
                            ),
                            seeds: a.seeds.min(b.seeds),
                        }),
                        _ => None,
                    })
                    .collect()
            })
            .collect();
        Grid {
            agents: self.agents,
            objects: self.objects,
            cells,
            seeds: self.seeds.min(base.seeds),
            segregate: self.segregate,
        }
    }

    fn at(&self, a: usize, m: usize) -> Option<Cell> {
        let i = self.agents.iter().position(|&v| v == a)?;
        let j = self.objects.iter().position(|&v| v == m)?;
        self.cells[i][j]
    }

    /// A markdown table (rows: agents, columns: objects) of `value ± spread`, then the min, the
    /// max and the training cell in numbers, as the paper's Fig. 12 gives them.
    fn section(
        &self,
        title: &str,
        value: fn(&Cell) -> (f64, f64),
        marked: Option<(usize, usize)>,
    ) -> String {
        let mut s = format!("\n{title}:\n\n| agents \\ objects |");
        for m in self.objects {
            s += &format!(" {m} |");
        }
        s += &format!("\n|---|{}\n", "---|".repeat(self.objects.len()));
        for (i, a) in self.agents.iter().enumerate() {
            s += &format!("| {a} |");
            for (j, m) in self.objects.iter().enumerate() {
                let mark = if marked == Some((*a, *m)) { "**" } else { "" };
                s += &match self.cells[i][j] {
                    Some(c) => format!(" {mark}{:.3} ± {:.3}{mark} |", value(&c).0, value(&c).1),
                    None => " - |".into(),
                };
            }
            s += "\n";
        }
        let all: Vec<(usize, usize, f64)> = self
            .agents
            .iter()
            .flat_map(|&a| self.objects.iter().map(move |&m| (a, m)))
            .filter_map(|(a, m)| self.at(a, m).map(|c| (a, m, value(&c).0)))
            .filter(|x| x.2.is_finite())
            .collect();
        let lo = all.iter().copied().min_by(|x, y| x.2.total_cmp(&y.2));
        let hi = all.iter().copied().max_by(|x, y| x.2.total_cmp(&y.2));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            s += &format!(
                "\nMin {:.3} ({} agents, {} objects), max {:.3} ({} agents, {} objects)",
                lo.2, lo.0, lo.1, hi.2, hi.0, hi.1
            );
            if let Some(c) = marked.and_then(|(a, m)| self.at(a, m)) {
                s += &format!(", training cell {:.3}", value(&c).0);
            }
            s += ".\n";
        }
        s
    }

    /// How many cells of a difference grid are more than 2 standard errors either way.
    fn verdict(&self) -> String {
        if self.cells.iter().flatten().flatten().any(|c| c.seeds < 2) {
            return "\nA side has one seed, so no spread over seeds: no cell is judged.\n".into();
        }
        let count = |value: fn(&Cell) -> (f64, f64), up: bool| {
            self.cells
                .iter()
                .flatten()
                .flatten()
                .filter(|c| {
                    let (d, se) = value(c);
                    if up {
                        d > 2.0 * se
                    } else {
                        d < -2.0 * se
                    }
                })
                .count()
        };
        let n = self.cells.iter().flatten().flatten().count();
        format!(
            "\nOf {n} cells, the return is higher by more than 2 standard errors in {} and lower \
                in {}; the {} ratio is lower (better) in {} and higher in {}.\n",
            count(|c| c.ret, true),
            count(|c| c.ret, false),
            ratio_name(self.segregate),
            count(|c| c.ratio, false),
            count(|c| c.ratio, true),
        )
    }

    #[cfg(feature = "viz")]
    fn plot(
        &self,
        value: fn(&Cell) -> f64,
        marked: Option<(usize, usize)>,
        diverging: bool,
        title: &str,
        path: &Path,
    ) -> Result<(), ExperimentError> {
        let map = crate::viz::heatmap::HeatMap {
            rows: self.agents.to_vec(),
            columns: self.objects.to_vec(),
            values: self
                .cells
                .iter()
                .map(|r| r.iter().map(|c| c.as_ref().map(value)).collect())
                .collect(),
            marked,
            diverging,
        };
        crate::viz::heatmap::plot_heatmap(&map, "objects", "agents", title, path)
            .map_err(|e| ExperimentError::content(path, e))
    }
}

/// `1 seed`, `5 seeds`.
fn seeds(n: usize) -> String {
    format!("{n} seed{}", if n == 1 { "" } else { "s" })
}

/// A path as the report shows it: relative to the working folder when it lies inside it (the
/// examples resolve experiment files' paths against the repository), so that a report does not
/// depend on where the repository is.
fn shown(path: &std::path::Path) -> &std::path::Path {
    let cwd = std::env::current_dir().ok();
    cwd.and_then(|d| path.strip_prefix(d).ok()).unwrap_or(path)
}
