"""The hang-1s cloth's Newton Jacobian through PARDISO: numeric factorisation and solve times.

Run it with the Python that has inertia and pypardiso installed (pip install -e '.[pardiso]' in the repository
root):

    python bench/factor.py --n 32 64 [--repeat 15]

The Jacobian of backward Euler at h = 1/60 (exact, nonsymmetric) on the hang cloth bent out of plane, with
symbolic analysis done once. Prints one JSON line per n: medians over --repeat of the factorisation after 30
vector products with OpenBLAS on its default threads ("factor_ms_blas_threaded") and inside the solver's
one-thread OpenBLAS limit ("factor_ms"), and of a solve ("solve_ms"); and, inside the limit, of the
definite Jacobian's (newton_fixed_iterations) factorisation as symmetric indefinite LDL^T
("factor_ms_definite_ldlt", PARDISO type -2) and as Cholesky ("factor_ms_definite", type 2, the solver's
choice), interleaved, all from one process."""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from inertia.benchmarks import hang_scene
from inertia.solve import ImplicitSolver, PardisoFactor, has_pardiso, serial_openblas


def measure(n, repeat):
    system = hang_scene(n).system
    solver = ImplicitSolver(system)
    x = system.x0.copy()
    x[:, 1] -= 0.3 * np.sin(3.0 * x[:, 0]) * x[:, 2]
    h = 1.0 / 60.0
    J = solver.assembler.jacobian(x, system.v0, 0.0, h, h, "exact").tocsr()
    J_def = solver.assembler.jacobian(x, system.v0, 0.0, h, h, "definite").tocsr()
    a, b = np.random.default_rng(0).random((2, J.shape[0]))

    def factor_ms(factor, A):
        for _ in range(30):  # what Newton does between factorisations: vector products
            a.dot(b)
        t0 = time.perf_counter()
        factor.factor(A.copy())
        return 1e3 * (time.perf_counter() - t0)

    factor = PardisoFactor("exact")
    factor.factor(J.copy())  # the analysis, once
    threaded = statistics.median(factor_ms(factor, J) for _ in range(repeat))
    with serial_openblas()():
        serial = statistics.median(factor_ms(factor, J) for _ in range(repeat))
        definite = {"cholesky": PardisoFactor("definite"), "ldlt": PardisoFactor("symmetric")}
        times = {k: [] for k in definite}
        for f in definite.values():
            f.factor(J_def.copy())
        for r in range(repeat):  # interleaved, alternating the order: drift between runs falls on both
            for k in (("cholesky", "ldlt") if r % 2 else ("ldlt", "cholesky")):
                times[k].append(factor_ms(definite[k], J_def))
        assert definite["cholesky"].mtype == 2  # positive definite: no fallback to LDL^T
        solves = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            y = factor.solve(b)
            solves.append(1e3 * (time.perf_counter() - t0))
    return {"bench": "factor", "n": n, "unknowns": J.shape[0], "nnz_A": int(J.nnz),
            "nnz_LU": int(factor.solver.iparm[17]), "mflop": int(factor.solver.iparm[18]),
            "factor_ms_blas_threaded": round(threaded, 2), "factor_ms": round(serial, 2),
            "factor_ms_definite": round(statistics.median(times["cholesky"]), 2),
            "factor_ms_definite_ldlt": round(statistics.median(times["ldlt"]), 2),
            "solve_ms": round(statistics.median(solves), 2),
            "solve_residual": float(np.linalg.norm(J @ y - b) / np.linalg.norm(b)), "repeat": repeat}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, nargs="+", default=[32, 64])
    p.add_argument("--repeat", type=int, default=15)
    args = p.parse_args(argv)
    if not has_pardiso():
        sys.exit("bench/factor.py needs pypardiso: pip install -e '.[pardiso]'")
    for n in args.n:
        print(json.dumps(measure(n, args.repeat)), flush=True)


if __name__ == "__main__":
    main()
