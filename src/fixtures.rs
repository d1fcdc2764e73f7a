//! Inputs several tests, examples and fuzz targets share.

/// The smallest swarm training run: 1 env of 2 agents and 1 square, 8 env steps per iteration,
/// 2 iterations with a checkpoint at the end, a mean/softmax DME policy of width 4. Tests make
/// their variants of it with `str::replace`.
pub const TINY_SWARM_RUN: &str = "seed = 3\niterations = 2\nenvs = 1\nsteps_per_env = 8\nrecord_agents = 2\ncheckpoint_every = 2\n\n[env]\nkind = \"swarm\"\n[env.scenario]\ntask = \"assemble\"\nepisode_length = 6\n[env.scenario.agents]\ncount = 2\n[[env.scenario.objects]]\nshape = \"square\"\nsize = 0.1\ncount = 1\n\n[network]\nagents_pooling = \"mean\"\nobjects_pooling = \"softmax\"\nphi = [4]\nproprio = [4]\nhead = [4]\n\n[trpo]\nvalue_minibatch = 4\nvalue_epochs = 1\n";
