"""The engines: ways of running one train passage (co-simulation, monolithic) behind one contract."""
