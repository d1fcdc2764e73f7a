//! One TRPO iteration, top to bottom: sample a batch from every env, values and GAE, the
//! policy step (gradient, conjugate gradient on Fisher-vector products, line search) beside the
//! value fit, then the log row.

use super::log::{beta_summary, mean_std_min_max};
use super::{Critic, IterationLog, TrainConfig, TrainError};
use crate::rl::gae::{explained_variance, gae};
use crate::rl::policy::GaussianPolicy;
use crate::rl::rollout::{choose_recorded, collect, Slot, SlotState, TrainEnv};
use crate::rl::trpo::{policy_step, Rejection, TrpoError};
use crate::rl::value::fit_value;
use crate::sim::env::derive_seed;
use dme::optim::{Adam, AdamConfig};
use dme::{SetNetwork, Workspace};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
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
}

impl Trainer {
    /// A fresh run of a validated config: networks drawn from the seed, env `i` seeded by
    /// `derive_seed(seed, i)`.
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        let envs = (0..config.envs).map(|i| config.make_env(derive_seed(config.seed, i as u64))).collect::<Result<Vec<_>, _>>()?;
        Self::with_envs(config, envs)
    }

    /// A fresh run on envs of your own (any [`TrainEnv`]); the config's `[env]` then only
    /// decides the network input sizes.
    pub fn with_envs(config: TrainConfig, envs: Vec<Box<dyn TrainEnv>>) -> Result<Self, TrainError> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let net = SetNetwork::new(config.policy_spec()?, &mut rng)?;
        let policy = GaussianPolicy::new(net, config.act_dim(), config.network.log_std, config.network.init_log_std)?;
        let value = SetNetwork::new(config.value_spec()?, &mut rng)?;
        let adam = Adam::new(AdamConfig { lr: config.trpo.value_lr, ..AdamConfig::default() }, value.num_params())?;
        let slots = envs
            .into_iter()
            .map(|env| {
                let recorded = choose_recorded(env.n_agents(), config.record_agents, &mut rng);
                Slot { env, state: SlotState { recorded, ..SlotState::default() } }
            })
            .collect();
        Ok(Trainer { config, policy, value, adam, rng, slots, iteration: 0, env_steps: 0, failures: 0, wall: 0.0 })
    }

    /// The config.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }
    /// The policy.
    pub fn policy(&self) -> &GaussianPolicy<f32> {
        &self.policy
    }
    /// The value network.
    pub fn value(&self) -> &SetNetwork<f32> {
        &self.value
    }
    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// One iteration: sample, GAE, TRPO step, value fit. Non-finite values reject the parts
    /// they touch (parameters restored, the reason logged under `rejected`); after
    /// `max_failures` such iterations in a row it returns [`TrainError::Diverged`].
    pub fn iterate(&mut self) -> Result<IterationLog, TrainError> {
        let start = Instant::now();
        let cfg = self.config.trpo.clone().check().map_err(TrpoError::from)?;
        let mut times = [0.0; 6];
        let mut fault: Option<String> = None;

        let central = self.config.network.critic == Critic::Central;
        let (steps, record) = (self.config.steps_per_env, self.config.record_agents);
        let batch = collect(&mut self.slots, &self.policy, steps, record, cfg.time_limit, central, &mut self.rng)?;
        times[0] = start.elapsed().as_secs_f64();
        self.env_steps += batch.env_steps as u64;

        let t = Instant::now();
        let mut ws = Workspace::new();
        // a centralised critic values each env step's global state once; its agents share it
        let (value_input, state_of) = match &batch.states {
            Some((states, of)) => (states, Some(of)),
            None => (&batch.obs, None),
        };
        let input_values: Vec<f64> = self.value.forward_with(value_input, &mut ws)?.iter().map(|v| *v as f64).collect();
        let values: Vec<f64> = match state_of {
            Some(of) => of.iter().map(|&k| input_values[k]).collect(),
            None => input_values,
        };
        let boot: Vec<f64> = match &batch.bootstrap_obs {
            Some(b) => self.value.forward_with(b, &mut ws)?.iter().map(|v| *v as f64).collect(),
            None => vec![],
        };
        let (adv, ret) = gae(&batch.rewards, &values, &batch.resolve(&boot), cfg.gamma, cfg.lambda)?;
        let ev = explained_variance(&values, &ret);
        let (fit_input, fit_targets) = match state_of {
            // the agents of one step share rewards, values and cuts, so their λ-returns agree
            Some(of) => {
                let mut targets = vec![f64::NAN; value_input.batch_size()];
                for (&k, &r) in of.iter().zip(&ret) {
                    targets[k] = r;
                }
                let kept: Vec<usize> = (0..targets.len()).filter(|&k| !targets[k].is_nan()).collect();
                if kept.len() == targets.len() {
                    (std::borrow::Cow::Borrowed(value_input), targets)
                } else {
                    (std::borrow::Cow::Owned(value_input.select(&kept)?), kept.iter().map(|&k| targets[k]).collect())
                }
            }
            None => (std::borrow::Cow::Borrowed(&batch.obs), ret.clone()),
        };
        times[1] = t.elapsed().as_secs_f64();

        let finite = adv.iter().chain(&ret).all(|x| x.is_finite());
        let mut report = None;
        let mut value_loss = f64::NAN;
        if !finite {
            fault = Some("non-finite advantages (rewards or values)".into());
        } else if batch.rewards.is_empty() {
            fault = Some("no samples were recorded".into());
        } else {
            // The policy step and the value fit are independent (both start from the values
            // before the fit): they run side by side, the sequential minibatch loop of the fit
            // on one core, the policy step's batched passes on the other.
            let (policy, value, adam, rng) = (&mut self.policy, &mut self.value, &mut self.adam, &mut self.rng);
            let (step, fit) = rayon::join(
                || policy_step(policy, &batch.obs, batch.actions.view(), &adv, &cfg),
                || {
                    let t = Instant::now();
                    let saved = (value.params().to_vec(), adam.clone());
                    let fit = fit_value(value, adam, &fit_input, &fit_targets, &cfg, rng);
                    (fit, saved, t.elapsed().as_secs_f64())
                },
            );
            let (r, st) = step?;
            times[2] = st.gradient;
            times[3] = st.fvp_cg;
            times[4] = st.line_search;
            if matches!(r.rejected, Some(Rejection::NonFiniteGradient | Rejection::BadCurvature)) {
                fault = Some(format!("policy step: {:?}", r.rejected.expect("matched")));
            }
            report = Some(r);
            let (fit, (saved_params, saved_adam), t_fit) = fit;
            times[5] = t_fit;
            match fit {
                Ok(l) if l.is_finite() && self.value.params().iter().all(|p| p.is_finite()) => value_loss = l,
                other => {
                    self.value.set_params(&saved_params)?;
                    self.adam = saved_adam;
                    let why = match other {
                        Err(e) => e.to_string(),
                        Ok(_) => "non-finite loss".into(),
                    };
                    fault.get_or_insert(format!("value fit: {why}"));
                }
            }
        }

        self.iteration += 1;
        let elapsed = start.elapsed().as_secs_f64();
        self.wall += elapsed;
        let (return_mean, return_std, return_min, return_max) = mean_std_min_max(&batch.episode_returns);
        let mean = |x: &[f64]| (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64);
        let lengths: Vec<f64> = batch.episode_lengths.iter().map(|&l| l as f64).collect();
        let r = report.unwrap_or(crate::rl::trpo::StepReport {
            surrogate_gain: 0.0,
            kl: 0.0,
            entropy: f64::NAN,
            line_search_steps: 0,
            rejected: None,
        });
        let rejected = match (&fault, r.rejected) {
            (Some(f), _) => f.clone(),
            (None, Some(x)) => format!("{x:?}"),
            (None, None) => String::new(),
        };
        let mut betas = beta_summary("policy", self.policy.net());
        betas.extend(beta_summary("value", &self.value));
        let log = IterationLog {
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
            explained_variance: ev,
            line_search_steps: r.line_search_steps,
            rejected,
            value_loss,
            betas,
            times,
            wall_time: self.wall,
            steps_per_second: batch.env_steps as f64 / elapsed,
            samples: batch.rewards.len(),
        };
        match fault {
            Some(f) => {
                self.failures += 1;
                if self.failures >= self.config.max_failures {
                    return Err(TrainError::Diverged { count: self.failures, last: f });
                }
            }
            None => self.failures = 0,
        }
        Ok(log)
    }
}
