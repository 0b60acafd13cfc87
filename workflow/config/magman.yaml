# A magman task where continuous actions matter: `snakemake --cores 2 --configfile
# workflow/config/magman.yaml` (run `magman`). The action-dimension study of actions.yaml on
# the public magman code's variant: the absolute-value position reward -|x - goal| (the
# published code's alternative to the quadratic one), a 150-step horizon (3 s, as published),
# the start at rest at x = 0 (the canonical start, row 0), plus an action cost
# -0.2 ||u||^2 (A^-2), which makes modulating the currents pay. On actions.yaml's task the
# coarse currents {0, 0.3, 0.6} A are already optimal (discrete's regret 0.2 % of the
# reference's return at m = 1); here it is 4.0 % at m = 1 and 4.9 % at m = 2
# (docs/studies/optimality.md).
#
# Grid, actions, epsilon and fine_grid's per-level points as actions.yaml. m = 1 and 2 have a
# reference optimum (pdtorch reference): every cell split x4 and x5 per axis, with 31 and 41
# currents at m = 1 and 11^2 and 15^2 at m = 2 (the lean sweep: 36 M state-action pairs);
# m = 3 and 4 have none (a fine 3-D or 4-D action grid is intractable): the report compares
# them with the best method's return.
run: magman
seed: 2016
systems:
  magman_1:
    model: magman
    params: {n_coils: 1, distance: absolute, action_cost: 0.2}
    grid: &grid
      - {count: 81}                 # x in [-0.035, 0.105] m
      - {count: 81, exponent: 1.5}  # v in [-0.4, 0.4] m/s, denser near 0
    actions: null                   # {0, 0.3, 0.6} A per coil
    viteration: &viteration {epsilon: 1.0e-8, max_iterations: 20000}
    evaluation: &evaluation {horizon: 150, initial_states: 50, trajectories: 3}
    reference: {factors: [4, 5], action_points: [31, 41]}
  magman_2:
    model: magman
    params: {n_coils: 2, distance: absolute, action_cost: 0.2}
    grid: *grid
    actions: null
    viteration: *viteration
    evaluation: *evaluation
    # measured 0.14 % apart (mean returns -1.18233 and -1.18072): certified to 0.2 %
    reference: {factors: [4, 5], action_points: [11, 15], layout: lean, tolerance: 0.002}
  magman_3:
    model: magman
    params: {n_coils: 3, distance: absolute, action_cost: 0.2}
    grid: *grid
    actions: null
    viteration: *viteration
    evaluation: *evaluation
    method_params:
      fine_grid: {points: 21}       # 21^3 = 9,261 (31^3 = 29,791: the run's budget)
  magman_4:
    model: magman
    params: {n_coils: 4, distance: absolute, action_cost: 0.2}
    grid: *grid
    actions: null
    viteration: *viteration
    evaluation: *evaluation
    method_params:
      fine_grid: {points: 15}       # 15^4 = 50,625 (31^4 = 923,521 is over max_candidates)
methods:
  discrete: {}
  fine_grid: {points: 31}
  chebyshev: {degree: 8, grid: 0, starts: 4, newton_steps: 25}
  chebyshev_refined:                # + 10 projected autograd steps on G itself
    {method: chebyshev, degree: 8, grid: 0, starts: 4, newton_steps: 25, refine_steps: 10}
  chebyshev_separable: {degree: 8, sweeps: 2, safeguard: true, newton_steps: 25, start: discrete}
  gradient: {steps: 10, radius: 0.25, expand: 1.5}
  monte_carlo: {samples: 100, seed: 0}
  binary_search: {levels: 10}
  cem: {population: 20, iterations: 5, elites: 5, seed: 0}
max_candidates: 100000
action_scaling:
  magman: [magman_1, magman_2, magman_3, magman_4]
