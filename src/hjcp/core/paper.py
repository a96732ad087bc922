"""The numbers the paper reports (50 trials per cell, alpha = 0.06), for side-by-side tables."""

PAPER_TRIALS = 50
PAPER_ALPHA = 0.06  # the alpha of both tables; the config's tables.alpha and certify.alpha default to it

# Table 1 (tab:single_comparison): violation, success, q_hat(0.06).
TABLE1 = {
    "member1": {"violation": 0.08, "success": 0.92, "q_hat": 1.61},
    "member2": {"violation": 0.22, "success": 0.78, "q_hat": 2.37},
    "member3": {"violation": 0.02, "success": 0.98, "q_hat": 0.87},
    "member4": {"violation": 0.04, "success": 0.96, "q_hat": 1.04},
    "member5": {"violation": 0.06, "success": 0.94, "q_hat": 1.16},
    "ensemble_multiple": {"violation": 0.04, "success": 0.96},
    "ensemble_single": {"violation": 0.06, "success": 0.94},
    "nominal": {"violation": 0.46, "success": 0.54},
}

# Table 2 (tab:ensemble_comparison), per subset: (mean, std) of the members, the best member,
# and the ensemble under each strategy.
TABLE2 = {
    "1-2": {"violation": ((0.15, 0.10), 0.08, 0.12, 0.12), "success": ((0.85, 0.10), 0.92, 0.88, 0.88)},
    "1-3": {"violation": ((0.11, 0.10), 0.02, 0.02, 0.06), "success": ((0.89, 0.10), 0.98, 0.98, 0.94)},
    "1-4": {"violation": ((0.09, 0.09), 0.02, 0.04, 0.08), "success": ((0.91, 0.09), 0.98, 0.96, 0.92)},
    "1-5": {"violation": ((0.08, 0.08), 0.02, 0.04, 0.06), "success": ((0.92, 0.08), 0.98, 0.96, 0.94)},
}
