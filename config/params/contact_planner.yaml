# contact_planner node (rebar_planner/nodes/contact_planner.py).
/**:
  ros__parameters:
    robot_file: ""                # "" -> config/robot/go1.yaml
    search_params_file: ""        # "" -> config/params/search.yaml (reachability, mode graph, A*)
    experience_params_file: ""    # "" -> config/params/experience.yaml (penalty, RBFs, priors, J_max)
    experience_db: ""             # "" -> ~/.local/share/rebar_planner/experience.sqlite
    reachability_cache_dir: ""    # "" -> ~/.cache/rebar_planner
    plan_timeout: 600.0           # s, PlanTraversal budget when the request gives 0
    plan_attempts: 3              # trials one PlanTraversal may run
    plan_transition_attempts: 3   # TO solves (fresh seeds) a PlanTraversal tries per transition; accumulation: 1
    reuse_stored_plans: true      # answer with the best plan a trial took to the same goal; false: always re-plan
    solver: ""                    # TO method asked of the servers: sqp, ipopt, fatrop; "" = theirs
    server_discovery_timeout: 30.0  # s to wait for a SolveTransition server
    transition_timeout: 300.0     # s, one SolveTransition call (BUSY answers and lost servers are retried within it)
    transition_retry_backoff_s: 0.1     # s, first wait when every TO server answered BUSY
    transition_retry_backoff_max_s: 2.0 # s, the waits double up to this
    service_queue_depth: 1000     # requests (and answers) /plan and /accumulate_experience keep: a burst is not dropped
    input_timeout: 10.0           # s a request waits for a grid or torso path still on its way
    experience_db_max_mb: 0.0     # MB the experience store may grow to (0: no cap); a trial beyond it fails as on a
                                  # full disk: answered STORE_ERROR (or the action aborted), nothing of it kept
