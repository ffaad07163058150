"""The estimation methods by name: what ``--method`` takes, each with a line saying what it is."""

METHODS = {
    "pipf": "physics-informed particle filter (the paper's PI-PF)",
    "pimcpf": "PI-PF with projected Metropolis-Hastings moves on each particle (PI-MCPF)",
    "pimcmc": "single-site Metropolis-Hastings chains with physical projection (PI-MCMC)",
    "pf": "the same particle filter without physical projection (ablation)",
    "icp": "greedy ICP registration of the box models to the observed points (baseline)",
}
