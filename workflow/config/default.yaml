# The full reproduction: `snakemake --cores 2` runs this config.
run: paper
seed: 2016
systems:
  # Grids chosen by measurement: on them the discrete greedy policy (eq. 4) swings up
  # both pendulums from hanging and reaches and holds the mountain car's goal (0.5, 0.5)
  # from rest at the bottom (the report's `discrete` rows show it).
  pendulum:
    params: {}
    grid:
      - {count: 100}                # theta, periodic: 0 (upright) is a core
      - {count: 101, exponent: 1.5} # theta_dot, denser near 0
    actions: null                   # {-3, -1, 0, 1, 3} V
    viteration: {epsilon: 1.0e-6, max_iterations: 10000}
    evaluation: {horizon: 200, initial_states: 100, trajectories: 3}
    # the reference optimum (pdtorch reference): every cell split x6 and x8 per axis, 61 and
    # 81 voltages, the lean sweep (2.4 GiB); the two resolutions' mean returns measured
    # 0.033 % apart, so certified to the default 0.1 % (docs, optimality page)
    reference: {factors: [6, 8], action_points: [61, 81], layout: lean}
    representations:                # multilinear: the paper's V (the claims are about it)
      multilinear: {}
      pchip: {methods: &smooth [discrete, fine_grid, chebyshev, chebyshev_refined, gradient]}
      bspline: {methods: *smooth}   # pchip: shape-preserving C1; bspline: cubic, V = TV
      # (on the 4-D systems below, for the run's time budget: pchip with discrete and the
      # two chebyshevs; fine_grid's 961 evaluations of the 4-D PCHIP per decision took 5 min
      # of the run per system)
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
    representations:
      multilinear: {}
      pchip: {methods: &smooth4d [discrete, chebyshev, chebyshev_refined]}
  mountain_car_3d:
    params: {}
    grid:
      - {count: 25, exponent: 1.5}  # x, denser near the goal (the grid's default centre)
      - {count: 25, exponent: 1.5}  # y, likewise
      - {count: 21, exponent: 2}
      - {count: 21, exponent: 2}
    actions: null                   # {-1, 0, 1}^2
    viteration: {epsilon: 1.0e-5, max_iterations: 10000}
    evaluation: {horizon: 400, initial_states: 100, trajectories: 3}
  # The reward-smoothness ablation: the paper's double pendulum has no action cost and its
  # 3-D mountain car an L1 distance (a kink at the goal by design); these variants make the
  # reward smooth at the goal, so that representation x reward form tells where chattering
  # comes from. Same grids and actions as the paper's entries, and the first 50 of their
  # seeded initial states (for the run's time budget); V-iteration by mpi (the same fixed
  # point within the bound, 3x faster: these need not match the paper's V bit for bit). The mountain
  # car's variant is the pseudo-Huber distance: smooth at the goal and L1 far from it, so
  # only the kink differs. (A quadratic distance, distance: quadratic, also changes the far
  # field: on this grid its greedy policy never leaves the valley, 0 % success for every
  # method, while the L1 V-function's policy earns more of the quadratic reward.)
  double_pendulum_action_cost:
    model: double_pendulum
    params: {action_cost: 0.05}     # - 0.05 (tau1^2 + tau2^2) in the reward
    grid:
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi}
    evaluation: {horizon: 200, initial_states: 50, trajectories: 3}
    representations:  # on multilinear what the claims and the comparisons with pchip use (budget)
      multilinear: {methods: &variant [discrete, fine_grid, chebyshev, chebyshev_refined]}
      pchip: {methods: *smooth4d}
  mountain_car_3d_huber:
    model: mountain_car_3d
    params: {distance: huber, huber_width: 0.05}  # quadratic within ~0.05 of the goal
    grid:
      - {count: 25, exponent: 1.5}
      - {count: 25, exponent: 1.5}
      - {count: 21, exponent: 2}
      - {count: 21, exponent: 2}
    actions: null
    viteration: {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi}
    evaluation: {horizon: 400, initial_states: 50, trajectories: 3}
    representations: {multilinear: {methods: *variant}, pchip: {methods: *smooth4d}}
  # Mirrors of Gymnasium's Pendulum-v1 and MountainCarContinuous-v0, for gym_eval only (no
  # evaluation block: sampled and V-iterated). Gymnasium's returns are undiscounted, so
  # gamma is close to 1 (on the mountain car the cheap way up is slow: 0.999 loses ~3.5).
  gym_pendulum:
    params: {gamma: 0.999}
    grid:
      - {count: 200}                # theta, periodic
      - {count: 201}                # theta_dot in [-8, 8]
    actions: null                   # {-2, -1, 0, 1, 2} N m
    viteration: {epsilon: 1.0e-4, max_iterations: 10000}
  gym_mountain_car:
    params: {gamma: 0.99998}
    grid:
      - {count: 151}                # position in [-1.2, 0.6]
      - {count: 151}                # velocity in [-0.07, 0.07]
    actions: null                   # {-1, -0.5, -0.25, -0.1, 0, 0.1, 0.25, 0.5, 1}
    viteration: {epsilon: 1.0e-5, max_iterations: 20000}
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
gym_eval:
  # Gymnasium's own environments as the referee (pdtorch gym-eval); seeds seed, seed+1, ...
  envs:
    Pendulum-v1: {system: gym_pendulum, episodes: 750}
    MountainCarContinuous-v0: {system: gym_mountain_car, episodes: 200}
  methods:                          # 1-D actions: own parameters (null: the methods block's)
    discrete: {}
    fine_grid: {points: 41}
    chebyshev: {degree: 8, starts: 1, newton_steps: 10}
    gradient: {steps: 10, radius: 0.25, expand: 1.5}
