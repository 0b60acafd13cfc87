"""The gain stage's bootstrap of the gain error, against the obvious alternatives.

``python benchmarks/gain_bootstrap.py``: 9,999 resamples of a 200-state, 4-D, 2-action fit,
three ways (median of 3 rounds): the batched weighted normal equations that
``pdtorch.gain`` uses (one matrix product, one batched solve), the same with ``einsum`` and a
batched ``pinv``, and a Python loop of ``lstsq`` on each resample.
"""

import time

import numpy as np

from pdtorch import gain

rng = np.random.default_rng(0)
dx = rng.normal(size=(200, 4))
u = rng.normal(size=(200, 2))
k = rng.normal(size=(2, 4))


def einsum_pinv(dx, u, k, B, seed):
    n = dx.shape[1]
    design = np.hstack([-dx, np.ones((dx.shape[0], 1))])
    c = np.random.default_rng(seed).multinomial(
        dx.shape[0], np.full(dx.shape[0], 1 / dx.shape[0]), B
    )
    g = np.einsum("bk,ki,kj->bij", c, design, design)
    r = np.einsum("bk,ki,km->bim", c, design, u)
    co = np.linalg.pinv(g) @ r
    kk = np.swapaxes(co[:, :n, :], 1, 2)
    return np.linalg.norm(kk - k, axis=(1, 2)) / np.linalg.norm(k)


def loop(dx, u, k, B, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(B):
        i = rng.integers(0, 200, 200)
        d = np.hstack([-dx[i], np.ones((200, 1))])
        co = np.linalg.lstsq(d, u[i], rcond=None)[0]
        out.append(np.linalg.norm(co[:4].T - k) / np.linalg.norm(k))
    return np.array(out)


for name, f in [
    ("matmul+solve (used)", gain._bootstrap_gain_errors),
    ("einsum+pinv (first version)", einsum_pinv),
    ("loop of lstsq", loop),
]:
    ts = []
    for _ in range(3):
        t = time.perf_counter()
        f(dx, u, k, 9999, 1)
        ts.append(time.perf_counter() - t)
    print(f"{name:30s} median {np.median(ts):.3f} s  [{min(ts):.3f}-{max(ts):.3f}]")
