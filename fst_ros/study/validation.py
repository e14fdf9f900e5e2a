"""Section 3 (Figs 4-5): a sprung mass and a constant force crossing the Table 2 beam.

References, both independent of the model's code: Fryba's closed-form modal
solution for the constant force, and scipy's DOP853 (rtol 1e-12) on the same
modal equations for the sprung mass.  Both are written out here from the paper's
equations, not taken from fst_ros.model.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import plotting
from .cases import Case
from .common import StudyOptions, StudyResult, failures, write_csv

MODE_COUNTS = (1, 10)  # "single mode approximation and multimode superposition"


def _table2(cfg) -> dict:
    rail, veh = cfg.track.rail, cfg.vehicle
    return dict(L=cfg.track.length, EI=rail.youngs_modulus * rail.second_moment, rho=rail.mass_per_length,
                v=veh.speed, M=veh.sprung_mass, k=veh.suspension_stiffness, g=cfg.gravity)


def _omega(p: dict, n_modes: int) -> np.ndarray:
    k = np.arange(1, n_modes + 1)
    return (k * np.pi / p["L"]) ** 2 * np.sqrt(p["EI"] / p["rho"])


def closed_form_midspan(t: np.ndarray, force: float, n_modes: int, p: dict) -> np.ndarray:
    """Fryba: midspan deflection (m) of a constant force crossing a simply supported beam from rest."""
    k = np.arange(1, n_modes + 1)
    w = _omega(p, n_modes)
    big = k * np.pi * p["v"] / p["L"]
    amp = 2 * force / (p["rho"] * p["L"]) / (w**2 - big**2)
    q = amp * (np.sin(np.outer(t, big)) - big / w * np.sin(np.outer(t, w)))
    return q @ np.sin(k * np.pi / 2)


def sprung_mass_dop853(t_eval: np.ndarray, n_modes: int, p: dict) -> tuple[np.ndarray, np.ndarray]:
    """Midspan deflection (m) and sprung-mass acceleration (m/s^2): undamped, beam at rest, mass on its static spring."""
    k = np.arange(1, n_modes + 1)
    w2 = _omega(p, n_modes) ** 2

    def f(t, y):
        q, zv, dq, dzv = y[:n_modes], y[n_modes], y[n_modes + 1 : 2 * n_modes + 1], y[-1]
        x = p["v"] * t
        phi = np.sin(k * np.pi * x / p["L"]) if 0 < x < p["L"] else np.zeros(n_modes)
        spring = p["k"] * (zv - phi @ q)
        return np.concatenate([dq, [dzv], -w2 * q + 2 / (p["rho"] * p["L"]) * spring * phi, [p["g"] - spring / p["M"]]])

    y0 = np.zeros(2 * n_modes + 2)
    y0[n_modes] = p["M"] * p["g"] / p["k"]
    sol = solve_ivp(f, (0, t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-15, max_step=1e-3)
    if not sol.success:
        raise RuntimeError(f"DOP853 reference failed: {sol.message}")
    deflection = np.sin(k * np.pi / 2) @ sol.y[:n_modes]
    accel = np.array([f(t, y)[-1] for t, y in zip(sol.t, sol.y.T, strict=True)])
    return deflection, accel


def run(opts: StudyOptions) -> StudyResult:
    result = StudyResult("validation")
    cases = []
    for n in MODE_COUNTS:
        cases.append(Case(f"sprung_{n}", {"track.rail.modes": n}, preset="paper_validation"))
        cases.append(Case(f"force_{n}", {"track.rail.modes": n, "vehicle.kind": "moving_force", "vehicle.force": 5750.0 * 9.81},
                          preset="paper_validation"))
    report = opts.run(cases)
    result.errors = failures(report)
    by = report.by_name()
    p = _table2(cases[0].resolve())
    series: dict[str, np.ndarray] = {}
    summary = []
    for n in MODE_COUNTS:
        sprung, force = by[f"sprung_{n}"], by[f"force_{n}"]
        if not (sprung.ok and force.ok):
            continue
        t = sprung.channels["t"]
        ref_z, ref_a = sprung_mass_dop853(t, n, p)
        closed = closed_form_midspan(force.channels["t"], 5750.0 * 9.81, n, p)
        pairs = {
            "sprung_mass_deflection": (sprung.channels["midpoint_rail_deflection"], ref_z, "DOP853"),
            "sprung_mass_acceleration": (sprung.channels["sprung_mass_acceleration"][:, 0], ref_a, "DOP853"),
            "moving_force_deflection": (force.channels["midpoint_rail_deflection"], closed, "closed form (Fryba)"),
        }
        series["t_s"] = t
        for name, (ours, ref, ref_name) in pairs.items():
            series[f"{name}_model_{n}modes"] = ours
            series[f"{name}_reference_{n}modes"] = ref
            scale = np.abs(ref).max()
            summary.append({"n_modes": n, "quantity": name, "reference": ref_name, "model_max_abs": float(np.abs(ours).max()),
                            "reference_max_abs": float(scale), "max_abs_error_over_peak": float(np.abs(ours - ref).max() / scale)})
        result.numbers[f"deflection_max_mm_{n}modes"] = float(sprung.channels["midpoint_rail_deflection"].max() * 1e3)
    n_t = min(len(v) for v in series.values()) if series else 0
    rows = [{k: float(v[i]) for k, v in series.items()} for i in range(n_t)]
    result.files.append(write_csv(opts.out / "validation_timeseries.csv", rows))
    result.files.append(write_csv(opts.out / "validation_summary.csv", summary))
    result.numbers["summary"] = summary
    if series:
        result.files += _plot(opts, series)
    return result


def _plot(opts: StudyOptions, s: dict) -> list:
    t = s["t_s"]
    fig, (ax,) = plotting.figure()
    for n, style in zip(MODE_COUNTS, ("-", "--"), strict=True):
        ax.plot(t, s[f"sprung_mass_deflection_model_{n}modes"] * 1e3, style, label=f"fst_ros sprung mass, {n} mode(s)")
        ax.plot(t, s[f"sprung_mass_deflection_reference_{n}modes"] * 1e3, ":", lw=2.5, alpha=0.6, label=f"DOP853, {n} mode(s)")
        ax.plot(t, s[f"moving_force_deflection_reference_{n}modes"][: t.size] * 1e3, "-.", lw=0.8,
                label=f"closed form, moving force, {n} mode(s)")
    ax.set(xlabel="time t (s)", ylabel="midpoint deflection (mm, down +)", title="Fig 4: sprung mass on the Table 2 beam")
    ax.legend(fontsize=7)
    f4 = plotting.save(fig, opts.out / "fig04_validation_deflection.png")
    fig, (ax,) = plotting.figure()
    for n, style in zip(MODE_COUNTS, ("-", "--"), strict=True):
        ax.plot(t, s[f"sprung_mass_acceleration_model_{n}modes"], style, label=f"fst_ros, {n} mode(s)")
        ax.plot(t, s[f"sprung_mass_acceleration_reference_{n}modes"], ":", lw=2.5, alpha=0.6, label=f"DOP853, {n} mode(s)")
    ax.set(xlabel="time t (s)", ylabel="sprung-mass acceleration (m/s$^2$, down +)", title="Fig 5: acceleration of the sprung mass")
    ax.legend(fontsize=7)
    f5 = plotting.save(fig, opts.out / "fig05_validation_acceleration.png")
    return [f4, f5]
