"""Kinematics: elementary transform chains, CasADi fk and Jacobians, compiled kernels,
workspace sampling. Imports only the package root (units, errors)."""
