"""The workflow's side of the library: the config, its checks, training a member to a checkpoint, the code
digests that rerun what changed, the jobs that rules call, and the ``hjcp`` command."""
