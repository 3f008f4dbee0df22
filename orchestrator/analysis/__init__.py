"""Studies on top of the engines: PDEM, MCS, PEM, the speed sweep, derived indices, the run budget."""
