"""What a problem is: envelopes, semantics, cost models, tolerances, groups and bounds, the
allocation, the problem-file schema and loader. Imports kinematics and the root; never cvxpy."""
