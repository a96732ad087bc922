"""Members meet filters: the controller grammar, evaluation cells, Phase 2 certification, the coverage audit,
member quality, risk control, subsets and the known-answer report."""
