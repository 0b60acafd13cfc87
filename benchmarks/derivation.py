"""Derivation benchmark: evaluations, time per 1,000 decisions and gap to the true max of G.

    python benchmarks/derivation.py --out results/bench/derivation.csv \
        [--vfunction results/quick/pendulum/vfunction.pt ...] [--states 100] [--repeats 3]

Same as ``pdtorch bench derive``; see pdtorch/testing/derivation_benchmark.py.
"""

import sys

from pdtorch.testing.derivation_benchmark import main

if __name__ == "__main__":
    sys.exit(main())
