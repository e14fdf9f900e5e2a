"""Wall time of the Fig 14 sweep (13 speeds x 3 Kp, full 104 m model), local processes against one process.

    .venv/bin/python benchmarks/sweep.py [--workers 2] [--reduced]

No cache is read or written.  One process runs the cases in this process, one after
the other (its stability-limit eigen-analysis once per Kp); N workers are spawned
processes, each with single-threaded BLAS.  Parallel efficiency = speed-up / N.
Target: the parallel sweep under 2 minutes on the 2-core machine.

Measured (2 cores, shared with other work): one process 46.7 s, 2 local processes 25.9 s,
speed-up 1.80, parallel efficiency 0.90 (78 s of simulated passages; 39 cases; results agree
to 5e-12 relative).
"""

from __future__ import annotations

import argparse
import json
import os
import time

from fst_ros.study import speed
from fst_ros.study.cases import REDUCED, Case
from fst_ros.study.sweep import default_workers, run_cases


def fig14_cases(reduced: bool) -> list[Case]:
    param, values, *_ = speed.SWEEPS["fig14"]
    size = REDUCED if reduced else {}
    return [Case(f"kp={kp:g},v={v:g}", {**size, param: kp, "vehicle.speed": v}) for kp in values for v in speed.SPEEDS]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--reduced", action="store_true", help="the CI-size model instead of the full one")
    args = parser.parse_args()
    cases = fig14_cases(args.reduced)
    # Warm the compiled kernel (numba's on-disk cache) so neither run pays the first compilation.
    run_cases(cases[:1], workers=1, cache_dir=None, progress=False)

    tic = time.perf_counter()
    serial = run_cases(cases, workers=1, cache_dir=None, progress=False)
    t_serial = time.perf_counter() - tic
    tic = time.perf_counter()
    parallel = run_cases(cases, workers=args.workers, cache_dir=None, progress=False)
    t_parallel = time.perf_counter() - tic

    # The same cases in a process with multithreaded BLAS and in single-threaded workers agree to rounding
    # (the static solve's summation order differs), not bit for bit.
    diff = max(abs(a.summary[k] / b.summary[k] - 1) for a, b in zip(serial.results, parallel.results, strict=True)
               if a.ok and b.ok for k in ("midpoint_rail_deflection_max", "impact_factor", "contact_force_max"))
    speedup = t_serial / t_parallel
    out = {
        "cases": len(cases), "model": "reduced" if args.reduced else "full (80 slabs, 70 rail modes)",
        "cpu_count": os.cpu_count(), "workers": args.workers,
        "one_process_s": round(t_serial, 2), "local_processes_s": round(t_parallel, 2),
        "speedup": round(speedup, 3), "parallel_efficiency": round(speedup / args.workers, 3),
        "failed": serial.failed + parallel.failed, "max_relative_difference": float(f"{diff:.2e}"),
        "target_met_under_120_s": t_parallel < 120.0,
        "simulated_s": round(sum(r.summary["simulated_time_s"] for r in serial.results if r.ok), 2),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
