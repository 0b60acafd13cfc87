# The smoothness study: `snakemake --cores 2 --configfile workflow/config/smoothness.yaml`.
# What closes the double pendulum's smoothness gap, factor by factor, with the paper's reward:
#   grid           paper (default.yaml's exponents) or goal-refined (same core counts, larger
#                  exponents: the gain ball spans 2-3 cells at the goal instead of 0.3)
#   critic         discrete (the V-iteration fixed point for U) or improved (pdtorch improve:
#                  per-core continuous actions from chebyshev_refined join U)
#   representation multilinear, pchip, bspline (B-spline V-iteration, lean layout, mpi)
# with the pendulum as the control. Every (grid, critic) pair is an ordinary system entry
# (`model:` names the registry system), so Snakemake caches each one on its own; the gain
# ball is the paper grid's default ball on every entry of a system, so the gain errors
# compare on the same states. The double pendulum runs the first 50 seeded initial states
# (the same prefix as the paper run's 100) and fine_grid on multilinear only (961 evaluations
# of a 4-D PCHIP or B-spline per decision). Two improvement rounds on the double pendulum:
# with one, chebyshev_refined's gain error on the paper grid stays at 0.49 (0.29 with two).
run: smoothness
seed: 2016
systems:
  pendulum_paper_discrete:
    model: pendulum
    grid: &pendulum_paper_grid
      - {count: 100}
      - {count: 101, exponent: 1.5}
    viteration: &pendulum_viteration {epsilon: 1.0e-6, max_iterations: 10000}
    evaluation: &pendulum_evaluation {horizon: 200, initial_states: 100, trajectories: 3}
    # default.yaml's pendulum reference (same grid, initial states and horizon): the regret
    # of every (critic, representation, method) lever on the paper grid
    reference: &pendulum_reference {factors: [6, 8], action_points: [61, 81], layout: lean}
    representations: &pendulum_representations
      multilinear: {}
      pchip: {}
      bspline: {algorithm: mpi}
    gain: &pendulum_gain {ball: [0.22551, 0.47838]}
  pendulum_paper_improved:
    model: pendulum
    grid: *pendulum_paper_grid
    viteration: *pendulum_viteration
    improvement: &improvement {method: chebyshev_refined, rounds: 2, tolerance: 1.0e-3}
    evaluation: *pendulum_evaluation
    reference: *pendulum_reference
    representations: *pendulum_representations
    gain: *pendulum_gain
  pendulum_refined_discrete:
    model: pendulum
    grid: &pendulum_refined_grid
      - {count: 100, exponent: 1.5}
      - {count: 101, exponent: 2.5}
    viteration: *pendulum_viteration
    evaluation: *pendulum_evaluation
    representations: *pendulum_representations
    gain: *pendulum_gain
  pendulum_refined_improved:
    model: pendulum
    grid: *pendulum_refined_grid
    viteration: *pendulum_viteration
    improvement: *improvement
    evaluation: *pendulum_evaluation
    representations: *pendulum_representations
    gain: *pendulum_gain
  double_pendulum_paper_discrete:
    model: double_pendulum
    grid: &dp_paper_grid
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
      - {count: 28, exponent: 1.3}
      - {count: 21, exponent: 1.5}
    viteration: &dp_viteration {epsilon: 1.0e-5, max_iterations: 10000, algorithm: mpi}
    evaluation: &dp_evaluation {horizon: 200, initial_states: 50, trajectories: 3}
    representations: &dp_representations
      multilinear: {}
      pchip: {methods: &smooth4d [discrete, chebyshev, chebyshev_refined, gradient]}
      bspline: {layout: lean, algorithm: mpi, methods: *smooth4d}
    gain: &dp_gain {ball: [0.03132, 0.0612, 0.03132, 0.0612]}
  double_pendulum_paper_improved:
    model: double_pendulum
    grid: *dp_paper_grid
    viteration: *dp_viteration
    improvement: &dp_improvement {method: chebyshev_refined, rounds: 2, chunk_size: 4096}
    evaluation: *dp_evaluation
    representations: *dp_representations
    gain: *dp_gain
  double_pendulum_refined_discrete:
    model: double_pendulum
    grid: &dp_refined_grid
      - {count: 28, exponent: 2.0}
      - {count: 21, exponent: 2.5}
      - {count: 28, exponent: 2.0}
      - {count: 21, exponent: 2.5}
    viteration: *dp_viteration
    evaluation: *dp_evaluation
    representations: *dp_representations
    gain: *dp_gain
  double_pendulum_refined_improved:
    model: double_pendulum
    grid: *dp_refined_grid
    viteration: *dp_viteration
    improvement: *dp_improvement
    evaluation: *dp_evaluation
    representations: *dp_representations
    gain: *dp_gain
methods:
  discrete: {}
  fine_grid: {points: 31}
  chebyshev: {degree: 8, grid: 0, starts: 4, newton_steps: 25}
  chebyshev_refined:                # + 10 projected autograd steps on G itself
    {method: chebyshev, degree: 8, grid: 0, starts: 4, newton_steps: 25, refine_steps: 10}
  gradient: {steps: 10, radius: 0.25, expand: 1.5}
# The report's "Smoothness study" section: per model, each entry's grid label (its critic is
# read off its improvement block); the first entry is the reference (the paper's grid and
# critic), whose discrete ss error and fine_grid chattering the targets must beat.
smoothness:
  pendulum:
    pendulum_paper_discrete: paper
    pendulum_paper_improved: paper
    pendulum_refined_discrete: goal_refined
    pendulum_refined_improved: goal_refined
  double_pendulum:
    double_pendulum_paper_discrete: paper
    double_pendulum_paper_improved: paper
    double_pendulum_refined_discrete: goal_refined
    double_pendulum_refined_improved: goal_refined
