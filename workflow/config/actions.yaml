# The action-dimension study: `snakemake --cores 2 --configfile workflow/config/actions.yaml`.
# The magnetic manipulation benchmark (magman) with 1, 2, 3 and 4 coils, one action per coil,
# so the action dimension m = n_coils grows while the state stays 2-D (V-iteration is cheap;
# the cost is the derivations at large m). Every level is an ordinary system entry (`model:`),
# from the same seeded initial states, with every method and the default run's parameters;
# the report's "Scaling with action dimension" section reads cost and results against m.
#
# V-iteration settings (not published for magman; chosen here): discount 0.98 per 0.02 s step,
# 81 x 81 cores (x equidistant, 1.75 mm apart, the goal 0.035 m a core; v denser near rest),
# per coil the currents {0, 0.3, 0.6} A (3^m discrete actions), epsilon 1e-8 (the rewards are
# below 0.005 in magnitude). Horizon 100 steps (2 s): from rest at 0 the discrete policy is at
# the goal after 0.4 s.
#
# fine_grid: 31 points per axis is 31^4 = 923,521 candidates per decision at m = 4, over
# max_candidates (100,000). The largest grid under the cap, 17^4 = 83,521, took 35-67 s per
# step of 50 states on the loaded machine (about 1 us of CPU per evaluation of G, at a tenth
# of a core): over an hour, past the run's budget; magman_4 sets 15 points (15^4 = 50,625
# evaluations per decision, 0.043 A apart) and magman_3 21 (21^3 = 9,261 instead of 31^3 =
# 29,791), odd counts, so the coarse currents 0, 0.3, 0.6 A are on both grids.
run: actions
seed: 2016
systems:
  magman_1:
    model: magman
    params: {n_coils: 1}
    grid: &grid
      - {count: 81}                 # x in [-0.035, 0.105] m
      - {count: 81, exponent: 1.5}  # v in [-0.4, 0.4] m/s, denser near 0
    actions: null                   # {0, 0.3, 0.6} A per coil
    viteration: &viteration {epsilon: 1.0e-8, max_iterations: 20000}
    evaluation: &evaluation {horizon: 100, initial_states: 50, trajectories: 3}
  magman_2:
    model: magman
    params: {n_coils: 2}
    grid: *grid
    actions: null
    viteration: *viteration
    evaluation: *evaluation
  magman_3:
    model: magman
    params: {n_coils: 3}
    grid: *grid
    actions: null
    viteration: *viteration
    evaluation: *evaluation
    method_params:
      fine_grid: {points: 21}       # 21^3 = 9,261 (31^3 = 29,791: the run's budget)
  magman_4:
    model: magman
    params: {n_coils: 4}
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
