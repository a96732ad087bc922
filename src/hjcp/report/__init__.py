"""Tables and figures from the evaluation's files."""
