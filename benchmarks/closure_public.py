"""Throughput of the public `activefiber.closure.contract` on (..., 3, 3) tensors against the
engine's own field kernel (`contract_fields` on (6, n, n, n)), 64³ points, 1 and 2 threads.

The public function reads the users' (m, 3, 3) arrays in place (a strided load per component,
a finiteness and symmetry pass, both triangles written back); the field kernel reads contiguous
components. Target: at least 20 M contractions/s on 2 threads through the public function,
within 1.3x of the kernel's rate. Writes `benchmarks/results/closure_public.md`.
"""

from __future__ import annotations

import time

import numpy as np

import activefiber
from activefiber import closure
from activefiber.tensors import SYM_INDEX
from _common import header, table, write

N = 64


def fields(rng, n):
    m = n**3
    mu = -np.sort(-rng.dirichlet([0.7, 0.7, 0.7], m), axis=1)
    rot, _ = np.linalg.qr(rng.normal(size=(m, 3, 3)))
    q = np.einsum("mia,ma,mja->mij", rot, mu, rot)
    q = 0.5 * (q + np.swapaxes(q, 1, 2))
    a = rng.normal(size=(m, 3, 3))
    a = a + np.swapaxes(a, 1, 2)
    rows, cols = zip(*SYM_INDEX)
    q6 = np.ascontiguousarray(q[:, rows, cols].T.reshape(6, n, n, n))
    a6 = np.ascontiguousarray(a[:, rows, cols].T.reshape(6, n, n, n))
    return q.reshape(n, n, n, 3, 3), a.reshape(n, n, n, 3, 3), q6, a6


def best(f, repeat=7):
    f()
    t = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        t = min(t, time.perf_counter() - t0)
    return t


def main():
    q, a, q6, a6 = fields(np.random.default_rng(2026), N)
    m = N**3
    out6 = np.empty_like(a6)
    out = np.empty_like(a)
    core = closure.engine_closure()
    rows = []
    for threads in (1, 2):
        activefiber.set_num_threads(threads)
        kernel = m / best(lambda: closure.contract_fields(q6, a6, out6)) / 1e6
        public = m / best(lambda: closure.contract(q, a)) / 1e6
        into = m / best(lambda: core.contract_tensors(q, a, out)) / 1e6
        rows.append([threads, kernel, public, into, kernel / public])
    z = np.random.default_rng(1).standard_normal((N, N, N)) + 0j
    fft_ms = best(lambda: np.fft.fftn(z)) * 1e3
    same = np.array_equal(closure.contract(q, a)[..., [i for i, _ in SYM_INDEX], [j for _, j in SYM_INDEX]],
                          np.moveaxis(closure.contract_fields(q6, a6)[0], 0, -1))
    text = header("Bingham closure: the public contract on (..., 3, 3) tensors",
                  f"{N}³ random feasible Q (eigenvalues Dirichlet(0.7)) and symmetric A; best of 7 calls. "
                  f"Public and field results bitwise equal: {same}. Machine-speed reference in the same run: "
                  f"`numpy.fft.fftn` of a {N}³ complex array took {fft_ms:.1f} ms (`closure.md` was measured "
                  "at 3.5 ms; a slower machine state lowers every rate).")
    text += "\n" + table(["threads", "field kernel (6, n, n, n), M/s", "closure.contract(Q, A), M/s",
                          "contract_tensors into out, M/s", "kernel / public"], rows)
    two = rows[-1]
    text += (f"\nTarget: >= 20 M/s on 2 threads through `closure.contract`, within 1.3x of the kernel: "
             f"{two[2]:.1f} M/s, ratio {two[4]:.2f} ({'met' if two[2] >= 20 and two[4] <= 1.3 else 'not met'}).\n")
    write("closure_public", text)


if __name__ == "__main__":
    main()
