//! One TRPO iteration, top to bottom: sample a batch from every env (while the previous batch's
//! value fit finishes on its own thread), values and GAE, the value fit started on its thread,
//! the policy step (gradient, conjugate gradient on Fisher-vector products, line search), then
//! the log row. Running the fit beside the policy step and the next sampling changes no result:
//! it starts from the same values and draws its minibatches where it would have in line.

use super::log::{beta_summary, mean_std_min_max, IterationTimes};
use super::{Critic, IterationLog, TrainConfig, TrainError};
use crate::rl::env::TrainEnv;
use crate::rl::gae::gae;
use crate::rl::policy::GaussianPolicy;
use crate::rl::rollout::{choose_recorded, collect, Batch, Slot, SlotState};
use crate::rl::stats::explained_variance;
use crate::rl::trpo::{policy_step, Rejection, StepReport};
use crate::rl::value::{fit_value_in_order, shuffled_epochs, ValueFitError};
use crate::sim::env::derive_seed;
use dme::optim::{Adam, AdamConfig};
use dme::{NetworkInput, SetNetwork, Workspace};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;
use std::time::Instant;

/// Networks, optimiser, envs and random stream of a run.
pub struct Trainer {
    pub(super) config: TrainConfig,
    pub(super) policy: GaussianPolicy<f32>,
    pub(super) value: SetNetwork<f32>,
    pub(super) adam: Adam,
    pub(super) rng: ChaCha8Rng,
    pub(super) slots: Vec<Slot>,
    pub(super) iteration: usize,
    pub(super) env_steps: u64,
    pub(super) failures: usize,
    pub(super) wall: f64,
    /// The value fit of the last batch, running on its own thread.
    pending_fit: Option<std::thread::JoinHandle<FitOutcome>>,
    /// The last finished value fit, for the next log row.
    pub(super) fit_report: Option<FitReport>,
}

/// What the value-fit thread hands back: the fitted network, Adam, the mean loss, seconds.
type FitOutcome = (SetNetwork<f32>, Adam, Result<f64, ValueFitError>, f64);

/// A finished value fit, logged in the row of the iteration it finished in (the next one).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct FitReport {
    /// Mean minibatch loss (`None`: the fit was rejected and undone).
    pub loss: Option<f64>,
    /// Why it was rejected.
    pub fault: Option<String>,
    /// Its duration.
    pub seconds: f64,
}

impl Trainer {
    /// A fresh run of a validated config: networks drawn from the seed, env `i` seeded by
    /// `derive_seed(seed, i)`.
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        let envs = (0..config.envs())
            .map(|i| config.make_env(derive_seed(config.seed(), i as u64)))
            .collect::<Result<Vec<_>, _>>()?;
        Self::with_envs(config, envs)
    }

    /// A fresh run on envs of your own (any [`TrainEnv`]); the config's `[env]` then only
    /// decides the network input sizes.
    pub fn with_envs(
        config: TrainConfig,
        envs: Vec<Box<dyn TrainEnv>>,
    ) -> Result<Self, TrainError> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed());
        let net = SetNetwork::new(config.policy_spec().clone(), &mut rng)?;
        let network = config.network();
        let mut policy =
            GaussianPolicy::new(net, config.act_dim(), network.log_std, network.init_log_std)?;
        if network.obs_norm {
            policy.start_obs_norm();
        }
        let mut value = SetNetwork::new(config.value_spec().clone(), &mut rng)?;
        // both networks act from here on; the policy step and the value fit set their own
        config.defect_scales().act(&mut policy, &mut value)?;
        let adam = Adam::new(
            AdamConfig { lr: config.trpo().value_lr, ..AdamConfig::default() },
            value.num_params(),
        )?;
        let slots = envs
            .into_iter()
            .map(|env| {
                let recorded = choose_recorded(env.n_agents(), config.record_agents(), &mut rng);
                Slot { env, state: SlotState { recorded, ..SlotState::default() } }
            })
            .collect();
        Ok(Trainer {
            config,
            policy,
            value,
            adam,
            rng,
            slots,
            iteration: 0,
            env_steps: 0,
            failures: 0,
            wall: 0.0,
            pending_fit: None,
            fit_report: None,
        })
    }

    /// The config.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }
    /// The policy.
    pub fn policy(&self) -> &GaussianPolicy<f32> {
        &self.policy
    }
    /// The value network, as of the last value fit that finished: [`Trainer::iterate`] leaves
    /// the fit on its batch running (it ends during the next iteration's sampling), and
    /// [`Trainer::finish_value_fit`] waits for it.
    pub fn value(&self) -> &SetNetwork<f32> {
        &self.value
    }

    /// Waits for the running value fit, if any, and takes its result: the fitted network and
    /// Adam state, or (when its loss or parameters are not finite) the ones before it, the fault
    /// going into the next log row.
    pub fn finish_value_fit(&mut self) -> Result<(), TrainError> {
        let Some(handle) = self.pending_fit.take() else { return Ok(()) };
        let (net, adam, loss, seconds) =
            handle.join().map_err(|_| TrainError::Panicked("the value fit thread"))?;
        self.fit_report = Some(match loss {
            Ok(l) if l.is_finite() && net.params().iter().all(|p| p.is_finite()) => {
                self.value = net;
                self.adam = adam;
                FitReport { loss: Some(l), fault: None, seconds }
            }
            other => {
                let why = match other {
                    Err(e) => e.to_string(),
                    Ok(_) => "non-finite loss".into(),
                };
                FitReport { loss: None, fault: Some(format!("value fit: {why}")), seconds }
            }
        });
        Ok(())
    }
    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// One iteration: sample, GAE, TRPO step, value fit. Non-finite values reject the parts
    /// they touch (parameters restored, the reason logged under `rejected`); after
    /// `max_failures` such iterations in a row it returns [`TrainError::Diverged`].
    pub fn iterate(&mut self) -> Result<IterationLog, TrainError> {
        crate::crash::crash_point("iteration:start");
        let start = Instant::now();
        let mut times = IterationTimes::default();

        // 1. A batch from every env; the previous batch's value fit runs beside it.
        let batch = self.sample()?;
        times.sampling = start.elapsed().as_secs_f64();

        // 2. Values and GAE, with the previous fit's network.
        self.finish_value_fit()?;
        let previous_fit = self.fit_report.take();
        let t = Instant::now();
        let Advantages { adv, ret, explained_variance, fit_input, fit_targets } =
            self.advantages(&batch)?;
        times.values_gae = t.elapsed().as_secs_f64();

        // 3. The value fit, on its own thread, and 4. the policy step.
        let mut fault: Option<String> = None;
        let mut report = None;
        if !adv.iter().chain(&ret).all(|x| x.is_finite()) {
            fault = Some("non-finite advantages (rewards or values)".into());
        } else if batch.rewards.is_empty() {
            fault = Some("no samples were recorded".into());
        } else {
            self.start_value_fit(fit_input.into_owned(), fit_targets)?;
            let scales = self.config.defect_scales().policy_step();
            let (r, st) = policy_step(
                &mut self.policy,
                &batch.obs,
                batch.actions.view(),
                &adv,
                self.config.trpo(),
                scales.as_ref(),
            )?;
            times.step = st;
            if matches!(r.rejected, Some(Rejection::NonFiniteGradient | Rejection::BadCurvature)) {
                fault = Some(format!("policy step: {:?}", r.rejected.expect("matched")));
            }
            report = Some(r);
        }
        let value_loss = match &previous_fit {
            Some(f) => {
                if let Some(why) = &f.fault {
                    fault.get_or_insert(why.clone());
                }
                times.value_fit = f.seconds;
                f.loss.unwrap_or(f64::NAN)
            }
            None => f64::NAN,
        };

        // 5. The log row, and the count of failed iterations in a row.
        self.iteration += 1;
        let elapsed = start.elapsed().as_secs_f64();
        self.wall += elapsed;
        let log =
            self.log_row(&batch, report, &fault, explained_variance, value_loss, times, elapsed);
        self.count_failure(fault)?;
        Ok(log)
    }

    /// Step 1: `steps_per_env` steps of every env with the current policy.
    fn sample(&mut self) -> Result<Batch, TrainError> {
        let central = self.config.network().critic == Critic::Central;
        let (steps, record) = (self.config.steps_per_env(), self.config.record_agents());
        let time_limit = self.config.trpo().time_limit;
        let batch = collect(
            &mut self.slots,
            &mut self.policy,
            steps,
            record,
            time_limit,
            central,
            &mut self.rng,
        )?;
        self.env_steps += batch.env_steps as u64;
        Ok(batch)
    }

    /// Step 2: the batch's values, GAE advantages and λ-returns (eq. 9 of the GAE paper), and
    /// what the value fit learns from them.
    fn advantages<'b>(&self, batch: &'b Batch) -> Result<Advantages<'b>, TrainError> {
        let cfg = self.config.trpo();
        let mut ws = Workspace::new();
        // a centralised critic values each env step's global state once; its agents share it
        let (value_input, state_of) = match &batch.states {
            Some((states, of)) => (states, Some(of)),
            None => (&batch.obs, None),
        };
        let input_values: Vec<f64> =
            self.value.forward_with(value_input, &mut ws)?.iter().map(|v| *v as f64).collect();
        let values: Vec<f64> = match state_of {
            Some(of) => of.iter().map(|&k| input_values[k]).collect(),
            None => input_values,
        };
        let boot: Vec<f64> = match &batch.bootstrap_obs {
            Some(b) => self.value.forward_with(b, &mut ws)?.iter().map(|v| *v as f64).collect(),
            None => vec![],
        };
        let (adv, ret) =
            gae(&batch.rewards, &values, &batch.resolve(&boot), cfg.gamma, cfg.lambda)?;
        let explained_variance = explained_variance(&values, &ret);
        let (fit_input, fit_targets) = match state_of {
            // the agents of one step share rewards, values and cuts, so their λ-returns agree
            Some(of) => {
                let mut targets = vec![f64::NAN; value_input.batch_size()];
                for (&k, &r) in of.iter().zip(&ret) {
                    targets[k] = r;
                }
                let kept: Vec<usize> =
                    (0..targets.len()).filter(|&k| !targets[k].is_nan()).collect();
                if kept.len() == targets.len() {
                    (Cow::Borrowed(value_input), targets)
                } else {
                    (
                        Cow::Owned(value_input.select(&kept)?),
                        kept.iter().map(|&k| targets[k]).collect(),
                    )
                }
            }
            None => (Cow::Borrowed(&batch.obs), ret.clone()),
        };
        Ok(Advantages { adv, ret, explained_variance, fit_input, fit_targets })
    }

    /// Step 3: starts the value fit on `input` and `targets`. It starts from the values before
    /// it, like the policy step, and the next batch's sampling does not need it: it runs on its
    /// own thread beside the policy step and the next sampling, and the next iteration collects
    /// it before its GAE. Its minibatch orders are drawn here, where a fit in line would have
    /// drawn them.
    fn start_value_fit(
        &mut self,
        input: NetworkInput<f32>,
        targets: Vec<f64>,
    ) -> Result<(), TrainError> {
        let epochs =
            shuffled_epochs(input.batch_size(), &self.config.trpo().value_fit(), &mut self.rng)?;
        let (mut net, mut adam) = (self.value.clone(), self.adam.clone());
        let defect = self.config.defect_scales();
        self.pending_fit = Some(std::thread::spawn(move || {
            let t = Instant::now();
            // The fit's tiles run one after the other on this thread: beside the policy step
            // and the sampling, which keep the other threads busy, a minibatch split over
            // them would wait for them at every step. The tiles and their order of summation
            // are the same on any number of threads, so this changes no result.
            let fit = || {
                defect.fit_value(&mut net, |net| {
                    fit_value_in_order(net, &mut adam, &input, &targets, epochs)
                })
            };
            let loss = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(one) => one.install(fit),
                Err(_) => fit(),
            };
            (net, adam, loss, t.elapsed().as_secs_f64())
        }));
        Ok(())
    }

    /// Step 5: the iteration's log row.
    #[allow(clippy::too_many_arguments)]
    fn log_row(
        &self,
        batch: &Batch,
        report: Option<StepReport>,
        fault: &Option<String>,
        explained_variance: f64,
        value_loss: f64,
        times: IterationTimes,
        elapsed: f64,
    ) -> IterationLog {
        let (return_mean, return_std, return_min, return_max) =
            mean_std_min_max(&batch.episode_returns);
        let mean = |x: &[f64]| (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64);
        let lengths: Vec<f64> = batch.episode_lengths.iter().map(|&l| l as f64).collect();
        let r = report.unwrap_or(StepReport {
            surrogate_gain: 0.0,
            kl: 0.0,
            entropy: f64::NAN,
            line_search_steps: 0,
            rejected: None,
        });
        let rejected = match (fault, r.rejected) {
            (Some(f), _) => f.clone(),
            (None, Some(x)) => format!("{x:?}"),
            (None, None) => String::new(),
        };
        let mut betas = beta_summary("policy", self.policy.net());
        betas.extend(beta_summary("value", &self.value));
        IterationLog {
            iteration: self.iteration,
            env_steps: self.env_steps,
            return_mean,
            return_std,
            return_min,
            return_max,
            episodes: batch.episode_returns.len(),
            episode_length: mean(&lengths),
            final_pair_distance: mean(&batch.final_pair_distances),
            surrogate_gain: r.surrogate_gain,
            kl: r.kl,
            entropy: r.entropy,
            explained_variance,
            line_search_steps: r.line_search_steps,
            rejected,
            value_loss,
            betas,
            times,
            wall_time: self.wall,
            steps_per_second: batch.env_steps as f64 / elapsed,
            samples: batch.rewards.len(),
        }
    }

    /// Counts a failed iteration (or clears the count); [`TrainError::Diverged`] after
    /// `max_failures` in a row.
    fn count_failure(&mut self, fault: Option<String>) -> Result<(), TrainError> {
        let Some(f) = fault else {
            self.failures = 0;
            return Ok(());
        };
        // an episode whose return went non-finite (a faulty reward) is ended: its return
        // would poison the log and the checkpoint, which accepts finite returns only
        for slot in self.slots.iter_mut().filter(|s| !s.state.episode_return.is_finite()) {
            slot.restart_episode(self.config.record_agents(), &mut self.rng)?;
        }
        self.failures += 1;
        if self.failures >= self.config.max_failures() {
            return Err(TrainError::Diverged { count: self.failures, last: f });
        }
        Ok(())
    }
}

/// What step 2 of an iteration hands on.
struct Advantages<'b> {
    /// GAE advantages, one per sample.
    adv: Vec<f64>,
    /// λ-returns, one per sample.
    ret: Vec<f64>,
    /// Of the values for the λ-returns.
    explained_variance: f64,
    /// The value fit's input: the observations, or each step's global state once.
    fit_input: Cow<'b, NetworkInput<f32>>,
    /// Its targets.
    fit_targets: Vec<f64>,
}
