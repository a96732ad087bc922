# The double integrator's recipe judged over ten seeds: its known-answer table for members 1 to 10.
#   snakemake -c2 results/double_integrator_ten_seeds/known_answer/summary.md \
#     --configfile configs/double_integrator.yaml configs/double_integrator_ten_seeds.yaml
results: results/double_integrator_ten_seeds
reference: null
seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
