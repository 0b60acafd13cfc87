# Small grids and few initial states: the whole pipeline in about 75 s (tests, CI). Every method
# runs on the pendulum, and once on a 2-D action box (double pendulum or mountain car).
run: quick
seed: 2016
systems:
  pendulum:
    params: {}
    grid:
      - {count: 40}
      - {count: 41, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 5000}
    evaluation: {horizon: 100, initial_states: 8, trajectories: 2}
    reference: {factors: [4, 5], action_points: [21, 31], tolerance: 0.01}  # small: seconds
    representations:                # multilinear: the paper's V; pchip: shape-preserving C1
      multilinear: {}
      pchip: {methods: [discrete, fine_grid, chebyshev]}
  double_pendulum:
    params: {}
    grid:
      - {count: 12}
      - {count: 9}
      - {count: 12}
      - {count: 9}
    actions: null
    viteration: {epsilon: 1.0e-4, max_iterations: 5000}
    evaluation: {horizon: 100, initial_states: 8, trajectories: 2}
    representations:  # every method on a 2-D action box once, between the two 4-D systems
      multilinear: {methods: [discrete, fine_grid, chebyshev, chebyshev_separable, gradient]}
  mountain_car_3d:
    params: {}
    grid:
      - {count: 13}
      - {count: 13}
      - {count: 9}
      - {count: 9}
    actions: null
    viteration: {epsilon: 1.0e-4, max_iterations: 5000}
    evaluation: {horizon: 200, initial_states: 8, trajectories: 2}
    representations:
      multilinear: {methods: [discrete, fine_grid, chebyshev, monte_carlo, binary_search, cem]}
  gym_pendulum:                     # for gym_eval only (no evaluation block)
    params: {gamma: 0.999}
    grid:
      - {count: 40}
      - {count: 41}
    actions: null
    viteration: {epsilon: 1.0e-4, max_iterations: 5000}
  gym_mountain_car:
    params: {gamma: 0.99998}
    grid:
      - {count: 41}
      - {count: 41}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 5000}
methods:
  discrete: {}
  fine_grid: {points: 11}
  chebyshev: {degree: 4}
  chebyshev_separable: {degree: 4, sweeps: 1}
  gradient: {steps: 4}
  monte_carlo: {samples: 25, seed: 0}
  binary_search: {levels: 6}
  cem: {population: 10, iterations: 3, elites: 3, seed: 0}
gym_eval:
  envs:
    Pendulum-v1: {system: gym_pendulum, episodes: 20}
    MountainCarContinuous-v0: {system: gym_mountain_car, episodes: 10}
  methods:                          # null: the methods block's parameters
    discrete: null
    fine_grid: {points: 21}         # 11 points (smallest force 0.2) strands 7 of 10 cars here
    chebyshev: null
    gradient: null
