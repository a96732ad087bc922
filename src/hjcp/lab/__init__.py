"""Outside the workflow: performance benchmarks (``bench``) and research probes (``probes``, ``diagnostics``,
the Stable-Baselines3 race). They measure and print; no workflow stage depends on them."""
