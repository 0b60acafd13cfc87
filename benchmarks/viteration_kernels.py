"""V-iteration benchmark: time to epsilon, plain vs mpi, CSR vs lean transitions.

    python benchmarks/viteration_kernels.py --config workflow/config/default.yaml \\
        [--system double_pendulum] [--counts 40 25 40 25] [--rounds 3] [--threads 2]

Same as ``pdtorch bench viter``; see pdtorch/bench.py. Prints a table of medians and the
ratios; timings on a shared machine are noisy, the ratios (measured in one run) less so.
"""

import argparse
import sys

import torch

from pdtorch.bench import add_viter_arguments, cmd_bench_viter


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_viter_arguments(parser)
    parser.add_argument("--threads", type=int, default=None, help="torch threads")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    cmd_bench_viter(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
