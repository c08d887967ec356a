"""Programs that allocate tolerances (cvxpy + Clarabel): rays and their closed form,
min-cost and max-volume, exact 2-D domains, streamed workspaces, continuous certification.
The only layer that imports cvxpy."""
