"""What every stage stands on: the protocols, rollouts, random streams, the conformal math, atomic files,
devices and threads, the config schema, and the paper's values. Nothing here imports the rest of hjcp."""
