"""Phase 1 and the filters: conformal calibration of members, calibration modes of an ensemble, strategies,
and the switching filters of Algorithms 1 and 2."""
