# JSON Schema of a pdtorch run config. pdtorch.config.validate() checks a config against it
# and fills its defaults, for every `pdtorch` command and for the Snakefile alike.
#
# Structure and types are checked here. System names, method names and method parameters
# are open at this level on purpose: the registries in pdtorch.systems and
# pdtorch.derivation are the source of truth for them (adding a system or a method must
# not need an edit here). pdtorch.config.validate() checks them right after this schema
# against the dataclass of each system and method (field names and types, then the class's
# own checks), naming the key and listing the valid choices.
$schema: "https://json-schema.org/draft/2020-12/schema"
title: pdtorch run config
type: object
additionalProperties: false
required: [run, systems, methods]
properties:
  run:
    description: Run name; outputs go to results/<run>/ and reports/<run>/.
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
  plugins:
    description: >-
      Classes to register besides the built-ins and the installed plugins' entry points, each
      module.path:Class (a System, derivation Method or Representation subclass, registered
      under its name attribute); the module is imported from the installed packages or the
      working directory.
    type: array
    items:
      type: string
      pattern: "^[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_.]*$"
  seed:
    description: Seed of the evaluation initial states and of the bootstrap.
    type: integer
    minimum: 0
    default: 0
  systems:
    description: The systems to sample, V-iterate and (with an evaluation block) evaluate.
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/identifier"}
    additionalProperties: {$ref: "#/$defs/system"}
  methods:
    description: >-
      Derivation methods with their parameters (null or {} for the defaults); each is
      evaluated on every system that has an evaluation block.
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/identifier"}
    additionalProperties: {$ref: "#/$defs/method"}
  stats:
    description: Statistics settings (pdtorch stats).
    type: object
    additionalProperties: false
    default: {}
    properties:
      resamples:
        description: Bootstrap resamples per confidence interval.
        type: integer
        minimum: 100
        default: 9999
      confidence:
        description: Level of the bootstrap confidence intervals.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
      equivalence_margin:
        description: >-
          Claim 4's equivalence margin (TOST of chebyshev - fine_grid per initial state), as a
          fraction of |fine_grid's mean average reward|.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.01
      floors:
        description: >-
          Practical-equivalence floors per outcome: a paired comparison (tests.csv, claims,
          report) whose Hodges-Lehmann shift is within its floor is "equal", whatever its
          p-value; a larger one decides as before.
        type: object
        additionalProperties: false
        default: {}
        properties:
          avg_reward:
            description: >-
              A fraction of the compared pair's mean |avg_reward| (the reward's own scale on
              that system).
            type: number
            minimum: 0
            default: 1.0e-4
          ss_error:
            description: A fraction of the system's success tolerance.
            type: number
            minimum: 0
            default: 0.01
          chattering:
            description: >-
              A fraction of the action span (chattering is |du| per step over the action span).
            type: number
            minimum: 0
            default: 1.0e-3
  max_candidates:
    description: >-
      Cap on the model evaluations of G (candidate actions) one decision of a method may make
      on an evaluated system (Method.evaluations_per_decision): parameters that would need
      more are a config error; set smaller ones for that system under
      systems.<s>.method_params.
    type: integer
    minimum: 1
    default: 100000
  action_scaling:
    description: >-
      Action-dimension studies for the report's "Scaling with action dimension" section:
      study name -> the system entries that are its levels (at least two; every entry
      evaluated, all of one model with the same initial states, action dimensions strictly
      increasing), e.g. {magman: [magman_1, magman_2, magman_3, magman_4]}.
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/identifier"}
    additionalProperties:
      type: array
      minItems: 2
      uniqueItems: true
      items: {$ref: "#/$defs/identifier"}
  smoothness:
    description: >-
      Smoothness studies for the report's "Smoothness study" section: study name -> {system
      entry: the label of its grid} (at least two entries; every entry evaluated, all of one
      model with the same initial states). An entry's critic is "improved" with an
      improvement block, else "discrete"; the first entry is the reference configuration
      (discrete critic), e.g. {double_pendulum: {dp_paper: paper, dp_paper_improved: paper,
      dp_refined: goal_refined}}.
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/identifier"}
    additionalProperties:
      type: object
      minProperties: 2
      propertyNames: {$ref: "#/$defs/identifier"}
      additionalProperties: {type: string, minLength: 1}
  resolution:
    description: >-
      Resolution studies for the report's convergence section: study name -> the system
      entries that are its grid levels, coarse to fine (at least two; every entry evaluated,
      all of the same model, cores strictly increasing). Each level is an ordinary system
      entry, so Snakemake caches it on its own.
    type: object
    minProperties: 1
    propertyNames: {$ref: "#/$defs/identifier"}
    additionalProperties:
      type: array
      minItems: 2
      uniqueItems: true
      items: {$ref: "#/$defs/identifier"}
  gym_eval:
    # Hook for the Gymnasium stage (workflow/rules/gym.smk, pdtorch gym-eval): when present,
    # results/<run>/gym_eval.csv is made and the report gets a Gymnasium section.
    description: Gymnasium evaluation of derived policies (pdtorch gym-eval).
    type: object
    additionalProperties: false
    required: [envs]
    properties:
      envs:
        description: >-
          Gymnasium environment id -> the config system whose V-function drives it
          (Pendulum-v1: gym_pendulum, MountainCarContinuous-v0: gym_mountain_car) and the
          number of seeded episodes.
        type: object
        minProperties: 1
        additionalProperties:
          type: object
          additionalProperties: false
          required: [system]
          properties:
            system: {$ref: "#/$defs/identifier"}
            episodes: {type: integer, minimum: 2, default: 100}
      methods:
        description: >-
          Methods to run: a list of names (parameters from the methods block) or a mapping
          name -> parameters (null: from the methods block).
        default: [discrete, fine_grid]
        oneOf:
          - type: array
            minItems: 1
            items: {$ref: "#/$defs/identifier"}
          - type: object
            minProperties: 1
            propertyNames: {$ref: "#/$defs/identifier"}
            additionalProperties: {$ref: "#/$defs/method"}
      seed:
        description: >-
          Seed of the first episode (episode i uses seed + i); default (filled in by
          pdtorch.config.validate) the run's seed.
        type: integer
        minimum: 0
      batch:
        description: Episodes run in parallel in one vector environment.
        type: integer
        minimum: 1
        default: 1000

$defs:
  identifier:
    type: string
    pattern: "^[a-z][a-z0-9_]*$"

  system:
    type: object
    additionalProperties: false
    required: [grid]
    properties:
      model:
        description: >-
          The registered system this entry runs (default: the entry's name), so that variants
          of one system (other constants, reward, grid) run side by side under their own
          names, e.g. double_pendulum_action_cost: {model: double_pendulum, params:
          {action_cost: 0.05}}.
        $ref: "#/$defs/identifier"
      params:
        description: >-
          Overrides of the system's constants (dataclass fields of the System subclass,
          checked against it by pdtorch.config.check).
        type: object
        default: {}
        propertyNames: {$ref: "#/$defs/identifier"}
        additionalProperties:
          type: [number, integer, boolean, string]
        properties:
          gamma:
            description: Discount factor; V-iteration is a contraction only for 0 < gamma < 1.
            type: number
            exclusiveMinimum: 0
            exclusiveMaximum: 1
          dt:
            description: Sampling period Ts in seconds.
            type: number
            exclusiveMinimum: 0
          substeps:
            description: RK4 steps per sampling period.
            type: integer
            minimum: 1
      grid:
        description: One entry per state dimension, in the system's state order.
        type: array
        minItems: 1
        items: {$ref: "#/$defs/grid_axis"}
      actions:
        description: >-
          The discrete action set U as one list of values per action dimension (its tensor
          grid); null for the system's default coarse set.
        type: [array, "null"]
        minItems: 1
        items:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: number}
        default: null
      viteration:
        type: object
        additionalProperties: false
        default: {}
        properties:
          epsilon:
            description: Stop when the sup-norm of the V update is at most epsilon.
            type: number
            exclusiveMinimum: 0
            default: 1.0e-6
          max_iterations:
            type: integer
            minimum: 1
            default: 10000
          algorithm:
            description: >-
              plain - the paper's iteration V <- T V; mpi - modified policy iteration: every
              full backup T V (which picks the greedy actions) is followed by
              evaluation_sweeps sweeps of the greedy actions only (1/|U| of the cost). Same
              fixed point; both stop when the full backup moves V by at most epsilon, so
              that the result is within gamma epsilon / (1 - gamma) of V*.
            enum: [plain, mpi]
            default: plain
          evaluation_sweeps:
            description: >-
              mpi only - single-action evaluation sweeps after each full backup (40: the
              fastest of 20 / 40 / 80 to epsilon on the full double pendulum and 3-D mountain
              car grids, pdtorch bench viter).
            type: integer
            minimum: 0
            default: 40
          layout:
            description: >-
              The sweep kernel. csr - the lean transitions are expanded to a CSR matrix of
              their 2^n memberships (about 200 bytes per state-action pair for 4-D systems);
              lean - the memberships are formed inside the sweep from the stored cells and
              fractions (45 bytes per pair): for grids whose CSR matrix does not fit.
            enum: [csr, lean]
            default: csr
          require_convergence:
            description: >-
              true: reaching max_iterations before epsilon fails the job (no V-function is
              written); false: a warning in the log and on the terminal, and a flag in the report.
            type: boolean
            default: false
      improvement:
        description: >-
          Continuous-action improvement of the critic (pdtorch improve,
          results/<run>/<system>/vfunction.improved.pt): from the V-iteration fixed point,
          rounds of deriving an action at every core with method, adding that one transition
          per core to the action set, and V-iterating again (warm-started). When present, the
          system's representations, evaluations and gains use the improved V-function.
        type: object
        additionalProperties: false
        properties:
          method:
            description: >-
              An entry of the methods block (with its parameters) or a registered derivation
              method.
            $ref: "#/$defs/identifier"
            default: chebyshev_refined
          params:
            description: Parameters on top of the method's (checked against its dataclass).
            type: object
            default: {}
          rounds:
            description: At most this many rounds.
            type: integer
            minimum: 1
            default: 1
          tolerance:
            description: Stop earlier when a round moves V by at most this (sup-norm).
            type: number
            minimum: 0
            default: 0
          epsilon:
            description: Each round's V-iteration epsilon; null - the viteration block's.
            type: [number, "null"]
            exclusiveMinimum: 0
            default: null
          chunk_size:
            description: Cores per derivation call (bounds memory).
            type: integer
            minimum: 1
            default: 2048
          objective:
            description: >-
              How G is computed at the cores - fused (compiled kernels) or eager (torch ops,
              the reference); the two agree within rounding.
            enum: [fused, eager]
            default: fused
      reference:
        description: >-
          A certified reference optimum for a 2-D-state system with at most 2 action
          dimensions and an evaluation block (pdtorch reference, results/<run>/<system>/
          reference.csv): V-iteration with every run cell split factors[i] times per axis and
          action_points[i] equidistant actions per action dimension, at two resolutions (the
          second is the reference, the first its check), the greedy policy rolled out from the
          run's initial states. The stage fails when the two mean discounted returns differ by
          more than tolerance (a fraction of the reference's). Regret is measured against it.
        type: object
        additionalProperties: false
        properties:
          factors:
            description: Cell splits per axis of the two resolutions (at least 4, increasing).
            type: array
            minItems: 2
            maxItems: 2
            items: {type: integer, minimum: 4}
            default: [4, 6]
          action_points:
            description: Equidistant actions per action dimension of the two resolutions.
            type: array
            minItems: 2
            maxItems: 2
            items: {type: integer, minimum: 2}
            default: [41, 61]
          tolerance:
            description: >-
              Largest relative difference of the two resolutions' mean discounted returns.
            type: number
            exclusiveMinimum: 0
            default: 0.001
          epsilon:
            description: V-iteration epsilon of both resolutions; null - the viteration block's.
            type: [number, "null"]
            exclusiveMinimum: 0
            default: null
          layout:
            description: >-
              The sweep kernel (as viteration.layout) - csr (faster) or lean (about a quarter
              of the memory: for fine action grids on two action dimensions).
            enum: [csr, lean]
            default: csr
      method_params:
        description: >-
          Per-method parameter overrides on this system, merged over the methods block's entry
          (pdtorch.method_budget), e.g. {fine_grid: {points: 15}} where 31 points per action
          dimension are too many candidates; the method keeps its name.
        type: object
        propertyNames: {$ref: "#/$defs/identifier"}
        additionalProperties: {$ref: "#/$defs/method"}
      representations:
        description: >-
          V-function representations to evaluate on (pdtorch.representations): name ->
          its parameters (checked against the representation's dataclass) and an optional
          methods list (null: every method of the methods block). multilinear is the paper's
          fuzzy V-function; every other one is built from it by `pdtorch represent`.
        type: object
        minProperties: 1
        default: {multilinear: {}}
        propertyNames: {$ref: "#/$defs/identifier"}
        additionalProperties: {$ref: "#/$defs/representation"}
      gain:
        description: >-
          The local-optimality stage (pdtorch gain, results/<run>/<system>/gain/<rep>.csv),
          run on evaluated systems whose goal has an LQR anchor: the seeded ball of states
          around the goal on which every method's local gain is fitted against the LQR gain K*.
        type: object
        additionalProperties: false
        default: {}
        properties:
          ball:
            description: >-
              Half-axes of the ball, one per state dimension (angles in rad); null - the grid's
              core spacing at the goal, scaled so that the LQR action reaches action_fraction
              of the action bound on the ball.
            type: [array, "null"]
            items: {type: number, exclusiveMinimum: 0}
            minItems: 1
            default: null
          states:
            description: Seeded states drawn uniformly in the ball (the run's seed).
            type: integer
            minimum: 10
            default: 200
          action_fraction:
            description: >-
              With ball null, the largest LQR action on the ball as a fraction of the action
              bound (below 1: the optimal policy is unsaturated there).
            type: number
            exclusiveMinimum: 0
            maximum: 1
            default: 0.5
      evaluation:
        description: >-
          Closed-loop evaluation settings; a system without this block is only sampled
          and V-iterated (e.g. one used only by gym_eval).
        type: object
        additionalProperties: false
        properties:
          horizon:
            description: Steps per closed-loop episode.
            type: integer
            minimum: 1
            default: 200
          initial_states:
            description: Initial states per system (the canonical start included); paired tests need at least 2.
            type: integer
            minimum: 2
            default: 100
          trajectories:
            description: Episodes whose full trajectories are stored (index 0, the canonical start, always).
            type: integer
            minimum: 1
            default: 3
          objective:
            description: >-
              How G and its gradient are computed: fused (compiled kernels, one loop per call)
              or eager (torch ops, the reference); they agree within rounding, so the key is
              part of the evaluations' cache key.
            enum: [fused, eager]
            default: fused

  grid_axis:
    description: >-
      Cores of one state dimension: either {count, exponent?, center?} (count cores,
      denser near center for exponent > 1; periodic dimensions span [-pi, pi)) or an
      explicit strictly increasing list {cores}.
    type: object
    additionalProperties: false
    properties:
      count: {type: integer, minimum: 2}
      exponent: {type: number, exclusiveMinimum: 0}
      center: {type: number}
      cores:
        type: array
        minItems: 2
        items: {type: number}
    x-message: "give either count (with optional exponent and center) or cores, not both"
    oneOf:
      - required: [count]
        not: {required: [cores]}
      - required: [cores]
        not:
          anyOf:
            - required: [count]
            - required: [exponent]
            - required: [center]

  method:
    description: >-
      A derivation method's parameters (null or {} for the method's defaults). Names, types
      and values are checked against the method's dataclass by pdtorch.config.validate, so
      every field the class accepts can be set (e.g. chebyshev degree: 4 or [4, 6], one
      degree per action dimension). method - the registered method to run under this name
      (default: the name itself), so one method can run twice with other parameters, e.g.
      chebyshev_refined: {method: chebyshev, refine_steps: 10}.
    type: [object, "null"]
    propertyNames: {$ref: "#/$defs/identifier"}
    properties:
      method: {$ref: "#/$defs/identifier"}

  representation:
    description: >-
      A V-function representation's parameters (null or {} for its defaults), checked against
      its dataclass by pdtorch.config.validate, and methods - the methods evaluated on it
      (null: all of the methods block).
    type: [object, "null"]
    propertyNames: {$ref: "#/$defs/identifier"}
    properties:
      methods:
        type: [array, "null"]
        minItems: 1
        uniqueItems: true
        items: {$ref: "#/$defs/identifier"}
