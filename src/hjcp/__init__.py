"""hjcp: HJ safety filters calibrated with conformal prediction (Tabbara, Yang and Sibai, L4DC 2026).

The names below are the public surface; see the README for a tour. They are
loaded on first use, so ``import hjcp`` stays cheap for jobs that need no torch.
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"  # a release: here, CITATION.cff and CHANGELOG.md

_EXPORTS = {
    # core
    "hjcp.core.protocols": ["NOMINAL", "Controller", "Decision", "Env", "Member"],
    "hjcp.core.rollout": ["Rollout", "simulate"],
    "hjcp.core.seeding": ["stream"],
    "hjcp.core.conformal": ["Certificate", "certify", "conformal_quantile", "conformal_rank", "coverage_distribution",
                            "coverage_p_value", "nonconformity_scores", "wilson_interval"],
    "hjcp.core.nominal": ["NominalController"],
    "hjcp.artifacts": ["read_ensemble_quantiles", "read_quantile"],
    # systems
    "hjcp.systems": ["SYSTEMS", "make_env"],
    "hjcp.systems.highway": ["STATE_NAMES", "Highway", "nominal_action"],
    "hjcp.systems.double_integrator": ["DoubleIntegrator"],
    # learn
    "hjcp.learn.ddpg": ["DDPGConfig", "backup_target", "train"],
    "hjcp.learn.member": ["DDPGMember", "MemberFileError", "load_member", "save_member"],
    # safety
    "hjcp.safety.calibration": ["calibrate", "safe_return"],
    "hjcp.safety.filters": ["EnsembleFilter", "SwitchingFilter"],
    "hjcp.safety.modes": ["MODES", "Mode", "joint_calibration", "quantile_record", "residuals"],
    # evaluate
    "hjcp.evaluate.names": ["parse_controller"],
    "hjcp.evaluate.trials": ["TrialSet"],
    "hjcp.evaluate.controllers": ["build_controller", "load_controller"],
    "hjcp.evaluate.cells": ["run_cell", "run_cells", "summarize"],
    "hjcp.evaluate.certification": ["run_certification"],
    "hjcp.evaluate.quality": ["CurveValidation", "alpha_curve", "best_member", "judge"],
    "hjcp.evaluate.risk": ["learn_then_test"],
    "hjcp.evaluate.coverage": ["deployment_coverage", "fresh_coverage"],
    "hjcp.evaluate.known_answer": ["member_report"],
    # pipeline
    "hjcp.pipeline.train_member": ["fit", "train_member"],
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
