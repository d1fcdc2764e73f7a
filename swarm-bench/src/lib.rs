//! swarm-bench: the Kilobot swarm world, tasks and TRPO trainer (issues 3 and 4; not built yet).
