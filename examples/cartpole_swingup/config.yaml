# The cart-pole swing-up (this package's system) with the built-in methods, this package's
# local_grid and its nearest_core V-function beside the multilinear one: quick sizes.
run: cartpole_quick
seed: 2016
systems:
  cartpole_swingup:
    grid:
      - {count: 7}        # x
      - {count: 7}        # x_dot
      - {count: 16}       # theta: periodic, an even count puts upright (0) on a core
      - {count: 11}       # theta_dot
    viteration: {epsilon: 1.0e-4, max_iterations: 5000}
    evaluation: {horizon: 100, initial_states: 8, trajectories: 2}
    representations:
      multilinear: {}
      nearest_core: {methods: [discrete, local_grid]}  # the crisp V: what interpolation buys
methods:
  discrete: {}
  fine_grid: {points: 11}
  chebyshev: {degree: 4}
  local_grid: {points: 5, width: 0.1, samples: 4, seed: 1}
