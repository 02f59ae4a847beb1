# Experience (paper section V) and the offline trial loop (section VI).
# The paper fixes the form of the penalty map and the RBFs and the uniform prior 0.01;
# w1, w2, w3, sigma and J_max are not given there: these values are ours.
/**:
  ros__parameters:
    # penalty delta = w1 * tanh(w2 * J + w3) (eq. 10); J = inf gives w1
    penalty_w1: 1.0
    penalty_w2: 0.01
    penalty_w3: 0.1
    # RBF standard deviation, in coparameter units of z = (chi_i, chi_i+1) (eq. 11)
    rbf_sigma: 0.02              # 0.05: a success spread to untried nearby footholds, and leads wandered onto them
    # mean penalty an RBF weight is measured against before any attempt (eq. 12)
    initial_mean_penalty: 0.5
    # prior of D: "uniform" (uniform_prior everywhere) or "obstacle" (proximity to obstacles)
    prior: obstacle              # the paper: a uniform prior found no path in 500 trials, this one did
    uniform_prior: 0.01
    obstacle_prior_scale: 0.5
    obstacle_prior_range_m: 0.10
    foot_radius_m: 0.02
    clearance_resolution_m: 0.01
    # trial loop: a transition cost above J_max ends the trial
    cost_max: 1000.0
    use_torso_path: true
    run_name: default
