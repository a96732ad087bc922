"""hjcp: HJ safety filters calibrated with conformal prediction (Tabbara, Yang and Sibai, L4DC 2026).

The names below are the public surface; see the README for a tour. They are
loaded on first use, so ``import hjcp`` stays cheap for jobs that need no torch.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "hjcp.calibration": ["calibrate", "safe_return"],
    "hjcp.conformal": ["Certificate", "certify", "conformal_quantile", "conformal_rank", "coverage_distribution",
                       "coverage_p_value", "nonconformity_scores", "wilson_interval"],
    "hjcp.controller": ["NOMINAL", "Controller", "Decision", "Member"],
    "hjcp.ddpg": ["DDPGConfig", "backup_target", "train"],
    "hjcp.env": ["STATE_NAMES", "Highway"],
    "hjcp.evaluation": ["build_controller", "parse_controller", "summarize"],
    "hjcp.filters": ["EnsembleFilter", "SwitchingFilter"],
    "hjcp.io": ["read_ensemble_quantiles", "read_quantile"],
    "hjcp.member": ["DDPGMember", "MemberFileError", "load_member", "save_member"],
    "hjcp.nominal": ["NominalController", "nominal_action"],
    "hjcp.rollout": ["Rollout", "simulate"],
    "hjcp.seeding": ["stream"],
    "hjcp.training": ["fit", "train_member"],
    "hjcp.quality": ["CurveValidation", "alpha_curve", "best_member", "judge"],
    "hjcp.risk": ["learn_then_test"],
    "hjcp.coverage": ["deployment_coverage", "fresh_coverage"],
    "hjcp.ensemble_calibration": ["MODES", "Mode", "joint_calibration", "quantile_record", "residuals"],
    "hjcp.systems": ["SYSTEMS", "Env", "make_env"],
    "hjcp.double_integrator": ["DoubleIntegrator"],
    "hjcp.known_answer": ["member_report"],
    "hjcp.certification": ["run_certification"],
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hjcp' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
