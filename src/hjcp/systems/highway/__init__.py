"""The paper's 10-D highway takeover: its state, dynamics and pi_nom (``dynamics``) and a gymnasium wrapper (``gym``)."""

from hjcp.systems.highway.dynamics import (  # noqa: F401
    ACTION_DIM, FEATURE_DIM, HARD_HIGH, HARD_LOW, INITIAL_HIGH, INITIAL_LOW, ONCOMING_CHOICES, STATE_DIM,
    STATE_NAMES, THETA_E, V_E, V_F, V_L, WIDE_HIGH, WIDE_LOW, X_E, X_F, X_L, Y_E, Y_F, Y_L, Highway,
    nominal_action, state_features, wrap_angle)
