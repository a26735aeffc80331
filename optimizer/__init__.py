"""CasADi/IPOPT refinement of B-spline paths; imports only the nnwarmstart core."""
