"""``speed-sweep`` (Figs 14, 15, 17) and ``spectra`` (Figs 16, 18, 19, 20).

A speed sweep is every value of one config key at every speed: impact factor
(eq. 13), contact-force increase rate (eq. 14, over the middle half of the rail)
and the maximum one-third-octave vibration level of the midpoint rail velocity.
"""

from __future__ import annotations

import numpy as np

from . import plotting, signals
from .cases import Case
from .common import StudyOptions, StudyResult, failures, write_csv

SPEEDS = [float(v) for v in range(20, 85, 5)]  # m/s, as Table 6
REDUCED_SPEEDS = [20.0, 50.0, 80.0]

SWEEPS = {
    "fig14": ("track.clip.stiffness", [25e6, 100e6, 200e6], "Kp", 1e-6, "MN/m"),
    "fig15": ("track.bearing.stiffness", [5.8e6, 4.4e6, 2.9e6], "Kb", 1e-6, "MN/m"),
    "fig17": ("track.slab.mass", [1640.0, 3280.0], "Ms", 1.0, "kg"),
}

# Spectra combinations: (label, overrides).  Fig 18-20 speeds are not stated: 22 m/s assumed (Section 4's base case).
# Fig 20's second legend entry is garbled ("Kp = 131 kN/mm"); read as Kp = 13 MN/m on the stiff 180 MN/m bearings.
SPECTRA = {
    "fig16": [("Kb 5.8 MN/m, 22 m/s", {"track.bearing.stiffness": 5.8e6, "vehicle.speed": 22.0}),
              ("Kb 5.8 MN/m, 80 m/s", {"track.bearing.stiffness": 5.8e6, "vehicle.speed": 80.0}),
              ("Kb 5800 MN/m, 22 m/s", {"track.bearing.stiffness": 5.8e9, "vehicle.speed": 22.0}),
              ("Kb 5800 MN/m, 80 m/s", {"track.bearing.stiffness": 5.8e9, "vehicle.speed": 80.0})],
    "fig18": [(f"Kp {kp:g} MN/m", {"track.clip.stiffness": kp * 1e6}) for kp in (13, 64, 182)],
    "fig19": [(f"Kb {kb:g} MN/m", {"track.bearing.stiffness": kb * 1e6}) for kb in (5.8, 180)],
    "fig20": [("Kp 182, Kb 5.8 MN/m", {"track.clip.stiffness": 182e6, "track.bearing.stiffness": 5.8e6}),
              ("Kp 13, Kb 180 MN/m", {"track.clip.stiffness": 13e6, "track.bearing.stiffness": 180e6})],
}


def _label(value: float, scale: float, unit: str, short: str) -> str:
    return f"{short} = {value * scale:g} {unit}"


def rail_levels(result, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One-third-octave levels of the midpoint rail velocity and the mid slab velocity (passage window)."""
    ch = result.channels
    window = signals.passage_window(ch, length)
    dt = float(ch["t"][1] - ch["t"][0])
    f, rail = signals.band_levels(ch["midpoint_rail_velocity"][window], dt)
    _, slab = signals.band_levels(ch["mid_slab_velocity"][window, 0], dt)
    return f, rail, slab, window


def speed_sweep(opts: StudyOptions, param: str, values: list, speeds: list[float] | None = None, name: str = "custom",
                short: str | None = None, scale: float = 1.0, unit: str = "", extra: dict | None = None) -> StudyResult:
    """Every value of ``param`` at every speed; CSV + figure ``speed_sweep_<name>``."""
    result = StudyResult(f"speed-sweep {name}")
    speeds = speeds or (REDUCED_SPEEDS if opts.reduced else SPEEDS)
    short = short or param.rsplit(".", 1)[-1]
    cases = [Case(f"{param}={value!r},v={v:g}", {**opts.size, **(extra or {}), param: value, "vehicle.speed": v})
             for value in values for v in speeds]
    report = opts.run(cases)
    result.errors = failures(report)
    rows = []
    for case, res in zip(cases, report.results, strict=True):
        row = {"parameter": param, "value": case.overrides[param], "speed_m_s": case.overrides["vehicle.speed"]}
        if res.ok:
            s = res.summary
            length = case.resolve().track.n_slabs * case.resolve().track.slab_pitch
            _, rail, _, _ = rail_levels(res, length)
            row.update(impact_factor=s["impact_factor"], contact_force_increase_rate_pct=s["contact_force_increase_rate"],
                       midpoint_rail_deflection_max_m=s["midpoint_rail_deflection_max"],
                       static_midpoint_rail_deflection_max_m=s["static_midpoint_rail_deflection_max"],
                       contact_force_max_N=s["contact_force_max"], rail_max_band_level_dB=float(np.nanmax(rail)),
                       mid_clip_force_max_N=s["mid_clip_force_max"], mid_clip_force_min_N=s["mid_clip_force_min"],
                       mid_bearing_force_max_N=s["mid_bearing_force_max"], cached=res.cached, error="")
        else:
            row["error"] = res.error
        rows.append(row)
    result.files.append(write_csv(opts.out / f"speed_sweep_{name}.csv", rows))
    result.numbers["rows"] = rows
    result.numbers["peaks"] = {
        str(value): {key: local_maxima([r for r in rows if r["value"] == value and not r["error"]], key)
                     for key in ("impact_factor", "contact_force_increase_rate_pct")}
        for value in values}
    result.numbers.update(computed=report.computed, cached=report.cached, failed=report.failed, wall_time_s=report.wall_time_s)
    good = [r for r in rows if not r["error"]]
    if good:
        third = "rail_max_band_level_dB" if name == "fig17" else "midpoint_rail_deflection_max_m"
        fig, axes = plotting.figure(1, 3, size=(13.0, 3.6))
        keys = [("impact_factor", "impact factor I (eq. 13)", 1.0),
                ("contact_force_increase_rate_pct", "contact force increase rate (%, eq. 14)", 1.0),
                (third, "max rail vibration level (dB re 1e-9 m/s)" if name == "fig17" else "max midpoint rail deflection (mm)",
                 1.0 if name == "fig17" else 1e3)]
        for i, value in enumerate(values):
            sel = [r for r in good if r["value"] == value]
            for ax, (key, _, factor) in zip(axes, keys, strict=True):
                ax.plot([r["speed_m_s"] for r in sel], [r[key] * factor for r in sel], marker=plotting.MARKERS[i % 6],
                        label=_label(value, scale, unit, short) if unit else f"{short} = {value:g}")
        for ax, (_, ylabel, _) in zip(axes, keys, strict=True):
            ax.set(xlabel="train speed v (m/s)", ylabel=ylabel)
            ax.legend(fontsize=7)
        fig.suptitle(f"{name}: {param} at 20-80 m/s" if name.startswith("fig") else f"{param} sweep")
        result.files.append(plotting.save(fig, opts.out / f"speed_sweep_{name}.png"))
    return result


def local_maxima(rows: list[dict], key: str = "impact_factor") -> list[float]:
    """Speeds (m/s) at which ``key`` has a strict local maximum along the sweep (ends excluded)."""
    rows = sorted(rows, key=lambda r: r["speed_m_s"])
    y = [r[key] for r in rows]
    return [rows[i]["speed_m_s"] for i in range(1, len(y) - 1) if y[i] > y[i - 1] and y[i] > y[i + 1]]


def named_sweep(opts: StudyOptions, name: str, speeds: list[float] | None = None) -> StudyResult:
    param, values, short, scale, unit = SWEEPS[name]
    return speed_sweep(opts, param, values, speeds, name=name, short=short, scale=scale, unit=unit)


def spectra(opts: StudyOptions, names: list[str] | None = None) -> StudyResult:
    """Rail and slab one-third-octave velocity levels for the combinations of Figs 16, 18-20."""
    result = StudyResult("spectra")
    names = names or list(SPECTRA)
    cases = [Case(f"{fig}: {label}", {**opts.size, **overrides}) for fig in names for label, overrides in SPECTRA[fig]]
    report = opts.run(cases)
    result.errors = failures(report)
    by = report.by_name()
    for fig in names:
        rows: dict[float, dict] = {}
        curves = []
        for label, _ in SPECTRA[fig]:
            res = by[f"{fig}: {label}"]
            if not res.ok:
                continue
            cfg = res.case.resolve()
            f, rail, slab, window = rail_levels(res, cfg.track.n_slabs * cfg.track.slab_pitch)
            curves.append((label, f, rail, slab))
            for fc, lr, ls in zip(f, rail, slab, strict=True):
                row = rows.setdefault(float(fc), {"band_centre_Hz": float(fc)})
                row[f"rail {label} (dB)"] = float(lr)
                row[f"slab {label} (dB)"] = float(ls)
            result.numbers[f"{fig}: {label}"] = {
                "rail_overall_dB": signals.overall_level(res.channels["midpoint_rail_velocity"][window]),
                "slab_overall_dB": signals.overall_level(res.channels["mid_slab_velocity"][window, 0]),
                "rail_max_band_dB": float(np.nanmax(rail)), "slab_max_band_dB": float(np.nanmax(slab)),
                "rail_level_above_20Hz_dB": _band_sum(f, rail, 20.0), "slab_level_above_20Hz_dB": _band_sum(f, slab, 20.0),
            }
        result.files.append(write_csv(opts.out / f"spectra_{fig}.csv", list(rows.values())))
        if curves:
            panels = 1 if fig == "fig16" else 2
            fig_, axes = plotting.figure(1, panels, size=(6.4 * (1 if panels == 1 else 1.6), 3.6))
            for i, (label, f, rail, slab) in enumerate(curves):
                axes[0].semilogx(f, rail, marker=plotting.MARKERS[i % 6], ms=3, label=label)
                if panels == 2:
                    axes[1].semilogx(f, slab, marker=plotting.MARKERS[i % 6], ms=3, label=label)
            for ax, what in zip(axes, ("(a) rail, midpoint", "(b) slab, at the mid bearing"), strict=False):
                ax.set(xlabel="one-third-octave band centre (Hz)", ylabel="velocity level (dB re 1e-9 m/s)", title=what)
                ax.legend(fontsize=7)
            result.files.append(plotting.save(fig_, opts.out / f"spectra_{fig}.png"))
    return result


def _band_sum(f: np.ndarray, levels: np.ndarray, f_min: float) -> float:
    sel = (f >= f_min) & np.isfinite(levels)
    return float(10 * np.log10(np.sum(10 ** (levels[sel] / 10)))) if sel.any() else float("nan")
