"""Consensus controllers: the protocol, the paper's dynamic feedback and the baselines."""
