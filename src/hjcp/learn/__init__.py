"""Learning a member: the networks, DDPG with the paper's discounted safety backup, and member checkpoints."""
