# Picked up automatically as the workflow profile (snakemake looks in profiles/default/).
rerun-incomplete: true
printshellcmds: false  # the jobs run scripts, so a shell command would print as None
show-failed-logs: true
# One torch thread per job: with -c2 two jobs share the two cores.
set-threads:
  train: 1
  calibrate: 1
  evaluate: 1
  evaluate_nominal: 1
  evaluate_selection: 1
  certify: 1
