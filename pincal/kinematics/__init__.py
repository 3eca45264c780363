"""Kinematics: batched Lie groups, the POE model of a Pinocchio chain, robots, error models, compliance.

The first stage of pincal's flow (model -> measurements -> identification -> calibrated model
-> export / view): nothing here imports from a later stage.
"""
