# The resolution study: `snakemake --cores 2 --configfile workflow/config/resolution.yaml`.
# Each system runs on three fuzzy grids, coarse to fine (the middle level is default.yaml's
# grid), with the default run's seeded initial states, horizons and derivation methods;
# the report's convergence section plots every metric against the cores and reads the
# claims on each level. Every level is an ordinary system entry (`model:` names the
# registry system), so Snakemake caches each one: adding a level runs only that level.
# V-iteration: mpi with 20 evaluation sweeps per backup, as in the measured run (the
# default is 40 since, a little faster on the full grids; the same V within the bound).
run: resolution
seed: 2016
systems:
  pendulum_l1:
    model: pendulum
    params: {}
    grid:
      - {count: 50}
      - {count: 51, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-6, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: &pendulum_representations
      multilinear: {}
      pchip: {methods: [discrete, fine_grid, chebyshev, gradient]}
      bspline: {methods: [discrete, fine_grid, chebyshev, gradient]}
  pendulum_l2:                      # default.yaml's grid
    model: pendulum
    params: {}
    grid:
      - {count: 100}
      - {count: 101, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-6, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: *pendulum_representations
  pendulum_l3:
    model: pendulum
    params: {}
    grid:
      - {count: 200}
      - {count: 201, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-6, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: *pendulum_representations
  # The double pendulum: 90,000, 345,744 (default.yaml) and 1,089,936 cores. bspline is
  # left out: its 3^4 = 81 memberships per (state, action) make 7.9e8 on the finest level,
  # ~9.5 GB as int32 indices and float64 weights before the CSR sweep copies them: over
  # the 8 GiB budget. pchip reads 4^4 = 256 core values per V(x): fine_grid (961 points)
  # on it measured 113 ms per decision against 21.8 on multilinear (chebyshev 26 vs 13),
  # so fine_grid runs on multilinear only here (add it to the list to run those jobs).
  double_pendulum_l1:
    model: double_pendulum
    params: {}
    grid:
      - {count: 20, exponent: 1.3}
      - {count: 15, exponent: 1.5}
      - {count: 20, exponent: 1.3}
      - {count: 15, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: &dp_representations
      multilinear: {}
      pchip: {methods: [discrete, chebyshev, gradient]}
  double_pendulum_l2:               # default.yaml's grid
    model: double_pendulum
    params: {}
    grid:
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: *dp_representations
  double_pendulum_l3:
    model: double_pendulum
    params: {}
    grid:
      - {count: 36, exponent: 1.3}
      - {count: 29, exponent: 1.5}
      - {count: 36, exponent: 1.3}
      - {count: 29, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi, evaluation_sweeps: 20}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    representations: *dp_representations
methods:
  discrete: {}
  fine_grid: {points: 31}
  chebyshev: {degree: 8, grid: 0, starts: 4, newton_steps: 25}
  gradient: {steps: 10, radius: 0.25, expand: 1.5}
resolution:
  pendulum: [pendulum_l1, pendulum_l2, pendulum_l3]
  double_pendulum: [double_pendulum_l1, double_pendulum_l2, double_pendulum_l3]
