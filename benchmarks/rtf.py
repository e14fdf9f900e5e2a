"""Real-time factor of the paper_fst model, measured side by side in one run.

    .venv/bin/python benchmarks/rtf.py [--sim-time 0.5]

Prints simulated seconds per wall second (one thread) for
  1. fst_ros's compiled RK4 (the product),
  2. a straightforward vectorised-numpy RK4 of the same equations,
  3. scipy.integrate.solve_ivp (RK45, rtol 1e-6) on fst_ros's own right-hand side,
their ratios, the cost per RK4 step, and how it scales with rail modes and slabs; then, side by side in
interleaved rounds (CPU time of this thread, so another process's load on the shared machine counts least),
the step cost of the kernel of another commit (benchmarks/before.py: by default HEAD, so a kernel change in the
work tree is timed against the last commit; --before COMMIT another) and of the work tree's, both loaded and
stepped alike (benchmarks/before.py), on the
paper-literal case, the like-for-like case (line_fst, half car, Hertz, dt auto) and six half cars, with the
multiply-adds per second of the clip coupling against the core's measured peak (benchmarks/peak.py).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import before  # noqa: E402  (benchmarks/ is on sys.path when this file is run)
import numpy as np  # noqa: E402
from peak import peak_rates  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from fst_ros.model import analysis, response  # noqa: E402
from fst_ros.model.config import load_config  # noqa: E402
from fst_ros.model.solver import RK4Solver  # noqa: E402
from fst_ros.model.system import TrackModel  # noqa: E402
from fst_ros.model.traffic import Traffic  # noqa: E402

DT = 4e-5


def compiled_rtf(model: TrackModel, sim_time: float, rear: float = 20.0) -> tuple[float, float, np.ndarray]:
    y0 = analysis.static_state(model, rear)
    solver = RK4Solver(model, y0, DT, 1.0, rear)
    solver.advance(10)  # JIT warm-up outside the timing
    solver = RK4Solver(model, y0, DT, 1.0, rear)
    n = int(round(sim_time / DT))
    tic = time.perf_counter()
    for _ in range(n // 25):  # chunks of one output interval, as the driver and the node do
        solver.advance(25)
    wall = time.perf_counter() - tic
    steps = 25 * (n // 25)
    return steps * DT / wall, wall / steps * 1e6, solver.y


class NumpyModel:
    """eq. 9-12 written as plain vectorised numpy (dense per-clip matrices), for comparison."""

    def __init__(self, model: TrackModel):
        self.m = model
        c = model.config
        self.kp, self.cp = c.track.clip.stiffness, c.track.clip.damping
        self.kb, self.cb = c.track.bearing.stiffness, c.track.bearing.damping
        nt, nr = model.n_track_dof, model.n_rail_modes
        # Clip / bearing shape matrices onto the slab DOFs.
        self.clip_slab = np.zeros((len(model.clip_x), nt - nr))
        for i, (slab, shape) in enumerate(zip(model.clip_slab, model.clip_shape, strict=True)):
            self.clip_slab[i, model.slab_dof(slab, np.arange(model.n_slab_modes)) - nr] = shape
        self.bearing_slab = np.zeros((len(model.bearing_x), nt - nr))
        for i, (slab, shape) in enumerate(zip(model.bearing_slab, model.bearing_shape, strict=True)):
            self.bearing_slab[i, model.slab_dof(slab, np.arange(model.n_slab_modes)) - nr] = shape
        self.slab_omega2 = np.repeat(model.slab_omega2, model.n_slabs)
        v = c.vehicle
        self.v = v
        self.kc, self.g = c.contact.stiffness, c.gravity
        self.k = np.arange(1, nr + 1)

    def rhs(self, y: np.ndarray, rear: float) -> np.ndarray:
        m, nr, nt, n = self.m, self.m.n_rail_modes, self.m.n_track_dof, self.m.n_dof
        q, a, veh = y[:nr], y[nr:nt], y[nt:n]
        dq, da, dveh = y[n : n + nr], y[n + nr : n + nt], y[n + nt :]
        clip = self.kp * (m.clip_phi @ q - self.clip_slab @ a) + self.cp * (m.clip_phi @ dq - self.clip_slab @ da)
        bearing = self.kb * (self.bearing_slab @ a) + self.cb * (self.bearing_slab @ da)
        x = rear + m.wheel_offsets
        on = (x > 0) & (x < m.length)
        phi = np.sin(np.outer(x, self.k) * np.pi / m.length) * on[:, None]
        zv, zw, dzv, dzw = veh[0::2], veh[1::2], dveh[0::2], dveh[1::2]
        contact = self.kc * np.maximum(zw - phi @ q, 0.0)
        spring = self.v.suspension_stiffness * (zv - zw) + self.v.suspension_damping * (dzv - dzw)
        acc = np.empty(n)
        acc[:nr] = -m.rail_omega2 * q + (-m.clip_phi.T @ clip + phi.T @ contact) / m.rail_modal_mass
        acc[nr:nt] = -self.slab_omega2 * a + (self.clip_slab.T @ clip - self.bearing_slab.T @ bearing) / self.m.config.track.slab.mass
        acc[nt::2] = self.g - spring / self.v.sprung_mass
        acc[nt + 1 :: 2] = self.g + (spring - contact) / self.v.wheel_mass
        return np.concatenate([y[n:], acc])


def numpy_rtf(model: TrackModel, sim_time: float, rear: float = 20.0) -> tuple[float, np.ndarray]:
    nm = NumpyModel(model)
    y = analysis.static_state(model, rear)
    n = int(round(sim_time / DT))
    s, speed, h = rear, model.config.vehicle.speed, DT
    tic = time.perf_counter()
    for _ in range(n):
        k1 = nm.rhs(y, s)
        k2 = nm.rhs(y + 0.5 * h * k1, s + 0.5 * h * speed)
        k3 = nm.rhs(y + 0.5 * h * k2, s + 0.5 * h * speed)
        k4 = nm.rhs(y + h * k3, s + h * speed)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s += h * speed
    return n * DT / (time.perf_counter() - tic), y


def solve_ivp_rtf(model: TrackModel, sim_time: float, rear: float = 20.0) -> tuple[float, int]:
    y0 = analysis.static_state(model, rear)
    speed = model.config.vehicle.speed

    def f(t, y):
        return response.derivatives(model, y, rear + speed * t)

    f(0.0, y0)
    tic = time.perf_counter()
    sol = solve_ivp(f, (0.0, sim_time), y0, method="RK45", rtol=1e-6, atol=1e-10)
    return sim_time / (time.perf_counter() - tic), sol.nfev


#: The side-by-side cases: (preset, overrides, dt) with dt None for solver.dt auto (simulate.plan_steps).
CASES = {
    "paper-literal (paper_fst, linear, 40 us)": ("paper_fst", {}, DT),
    "like for like (line_fst, half car, Hertz, auto)": ("line_fst", {"vehicle.kind": "half_car", "contact.law": "hertz",
                                                                      "solver.dt": "auto"}, None),
    "line_fst (endless, 1/8 car, linear, 40 us)": ("line_fst", {"solver.dt": DT}, DT),
    "six half cars (line_fst, Hertz, auto)": ("line_fst", {"vehicle.kind": "half_car", "vehicle.cars": 6,
                                                            "contact.law": "hertz", "solver.dt": "auto"}, None),
}


def clip_multiply_adds(model: TrackModel) -> int:
    """Multiply-adds of one RK4 step's rail/clip coupling: each entry of the clip tables (the mirror-split half
    table, or the ring's quarter table) once each way, 4 stages."""
    data = model.kernel_data
    return 4 * 2 * (data.clip_phi_pair.size + data.clip_phi_quad.size)


def before_after(rounds: int, steps: int, commit: str) -> None:
    """Step cost before (the kernel of ``commit``) / after on each case, interleaved rounds, thread CPU time;
    medians and ratios."""
    from fst_ros.model import simulate

    old, today = before.load(commit), before.load(before.WORK_TREE)
    lines = {}
    for name, (preset, overrides, dt) in CASES.items():
        config = load_config(preset=preset, overrides={"vehicle.start_position": 30.0, "solver.duration": 1.0, **overrides})
        model = TrackModel(config)
        dt = simulate.plan_steps(model).dt if dt is None else dt
        rear = config.vehicle.start_position + model.section_offset
        y0 = analysis.initial_state(model)
        new = RK4Solver(model, y0, dt, 1.0, rear, allow_unstable=True)
        traffic = Traffic(new, config.vehicle.headway) if model.endless else None
        if traffic is not None:
            traffic.advance(new, 1)  # wheels placed; the old kernel steps the same wheel table (no traffic events)
        was = before.BeforeSolver(old, model, new.y, dt, new.rear_position, new.wheel_table.copy())
        new = before.BeforeSolver(today, model, new.y, dt, new.rear_position, new.wheel_table.copy())
        lines[name] = (model, dt, new, was)
    for _, _, new, was in lines.values():
        new.advance(5)
        was.advance(5)
    times = {name: ([], []) for name in lines}
    for _ in range(rounds):
        for name, (_, _, new, was) in lines.items():
            for solver, out in ((was, times[name][0]), (new, times[name][1])):
                tic = time.thread_time()
                solver.advance(steps)
                out.append((time.thread_time() - tic) / steps * 1e6)
    rates = peak_rates()
    print(f"before (kernel of {commit}) and after, median of {rounds} interleaved rounds of {steps} steps "
          f"(thread CPU time); core peak: dot {rates['dot'] / 1e9:.2f}, gemv {rates['gemv'] / 1e9:.2f} G multiply-adds/s")
    print(f"  {'case':50s} {'dt us':>6s} {'before':>8s} {'after':>8s} {'x faster':>8s} {'RTF after':>9s} "
          f"{'clip G/s':>8s}")
    print("  (clip G/s: the step's clip-coupling multiply-adds over the whole step's time)")
    for name, (model, dt, _, _) in lines.items():
        b, a = np.median(times[name][0]), np.median(times[name][1])
        ratio = float(np.median(np.array(times[name][0]) / np.array(times[name][1])))
        print(f"  {name:50s} {dt * 1e6:6.1f} {b:8.2f} {a:8.2f} {ratio:8.2f} {dt * 1e6 / a:9.2f} "
              f"{clip_multiply_adds(model) / a / 1e3:8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sim-time", type=float, default=0.5, help="simulated seconds for the compiled RK4")
    parser.add_argument("--before-after-only", action="store_true", help="only the before/after comparison")
    parser.add_argument("--rounds", type=int, default=9, help="interleaved rounds of the before/after comparison")
    parser.add_argument("--before", default=before.BEFORE, metavar="COMMIT",
                        help=f"the commit whose kernel is 'before' (default {before.BEFORE})")
    args = parser.parse_args()
    before_after(args.rounds, 2000, args.before)
    if args.before_after_only:
        return
    model = TrackModel(load_config(preset="paper_fst"))
    print(f"paper_fst: {model.n_rail_modes} rail modes, {model.n_slabs} slabs x {model.n_slab_modes} modes, "
          f"{model.n_wheels} wheels, {2 * model.n_dof} states, Kc = {model.config.contact.stiffness:g} N/m, dt = {DT * 1e6:g} us")
    rtf_fast, us_step, y_fast = compiled_rtf(model, args.sim_time)
    numpy_time = min(0.05, args.sim_time)
    rtf_np, y_np = numpy_rtf(model, numpy_time)
    _, _, y_fast_short = compiled_rtf(model, numpy_time)
    agree = np.abs(y_np - y_fast_short).max() / np.abs(y_fast_short).max()
    ivp_time = 0.01
    rtf_ivp, nfev = solve_ivp_rtf(model, ivp_time)
    print(f"{'method':44s} {'real-time factor':>17s} {'fst_ros is x faster':>20s}")
    print(f"{'fst_ros compiled RK4 (' + format(args.sim_time, 'g') + ' s simulated)':44s} {rtf_fast:17.3f} {1.0:20.1f}")
    print(f"{'plain vectorised-numpy RK4 (' + format(numpy_time, 'g') + ' s)':44s} {rtf_np:17.4f} {rtf_fast / rtf_np:20.1f}")
    print(f"{'solve_ivp RK45 rtol=1e-6 (' + format(ivp_time, 'g') + ' s, ' + str(nfev) + ' evals)':44s} "
          f"{rtf_ivp:17.4f} {rtf_fast / rtf_ivp:20.1f}")
    print(f"cost per RK4 step: {us_step:.2f} us (4 right-hand sides); numpy RK4 agrees to {agree:.1e} (relative)")
    print("scaling of the step cost (us):")
    for modes_ in (35, 70, 140):
        for slabs in (40, 80, 160):
            m = TrackModel(load_config(preset="paper_fst", overrides={"track.rail.modes": modes_, "track.n_slabs": slabs}))
            _, us, _ = compiled_rtf(m, 0.1, rear=5.0)
            print(f"  rail modes {modes_:4d}  slabs {slabs:4d}  clips {len(m.clip_x):4d}: {us:7.2f} us/step")


if __name__ == "__main__":
    main()
