# tests/evaluate/test_known_answer.py: the double integrator's known answer on two of its members (its goals are
# per member), laid over configs/double_integrator.yaml. Members 1 and 2 are those of `make run`, byte for byte.
results: results/known_answer_members
seeds: [1, 2]
evaluation:
  subsets: ["1-2"]
certify:
  policies: ["ensemble1-2_multiple", "members"]
