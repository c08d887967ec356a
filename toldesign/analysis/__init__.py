"""Numeric checks of given tolerances: direct analysis (in memory and streamed), nonlinear
validation, statistical yields. Imports model, kinematics and the root; never cvxpy."""
