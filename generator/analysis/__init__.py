"""Analysis: closed-loop simulation and its metrics, mismatch and robustness maps, the design
report and the GIPSA benchmark specification."""
