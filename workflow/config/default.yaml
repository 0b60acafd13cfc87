# The full reproduction: `snakemake --cores 2` runs this config.
run: paper
seed: 2016
systems:
  # Grids chosen by measurement (see the foundation issue's note): the discrete greedy
  # policy swings up both pendulums and reaches and holds the mountain car's goal.
  pendulum:
    params: {}
    grid:
      - {count: 100}                # theta, periodic: 0 (upright) is a core
      - {count: 101, exponent: 1.5} # theta_dot, denser near 0
    actions: null                   # {-3, -1, 0, 1, 3} V
    viteration: {epsilon: 1.0e-6, max_iterations: 10000}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
  double_pendulum:
    params: {}
    grid:
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
    actions: null                   # {-3, 0, 3} x {-1, 0, 1} N m
    viteration: {epsilon: 1.0e-5, max_iterations: 10000}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
  mountain_car_3d:
    params: {}
    grid:
      - {count: 25, center: 0.5, exponent: 1.5}
      - {count: 25, center: 0.5, exponent: 1.5}
      - {count: 21, exponent: 2}
      - {count: 21, exponent: 2}
    actions: null                   # {-1, 0, 1}^2
    viteration: {epsilon: 1.0e-5, max_iterations: 10000}
    evaluation: {horizon: 400, initial_states: 100, trajectories: 3}
methods:
  discrete: {}
  fine_grid: {points: 11}
  chebyshev: {degree: 8, grid: 0, starts: 4, newton_steps: 25}
  chebyshev_separable: {degree: 8, sweeps: 2, safeguard: true, newton_steps: 25}
  gradient: {steps: 10, radius: 0.25, expand: 1.5}
  monte_carlo: {samples: 100, seed: 0}
  binary_search: {levels: 10}
  cem: {population: 20, iterations: 5, elites: 5, seed: 0}
