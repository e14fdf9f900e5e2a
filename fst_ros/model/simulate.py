"""Offline driver: one configured run, sampled at ``solver.output_interval``.

Collects states from :class:`~fst_ros.model.solver.RK4Solver` and derives the
channels and the summary of docs/MODEL.md (Offline runs).  History is kept here, not in
the solver.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import analysis, response, sensors
from .config import ModelConfig
from .forces import HERTZ
from .peaks import Extremes
from .sampling import profile_x
from .sensing import SensorBank, sensor_bands
from .solver import RK4Solver, check_step
from .system import TrackModel
from .traffic import Traffic


@dataclass
class StepPlan:
    """The step chosen for a model, with its stability limit."""

    dt: float
    dt_limit: float
    steps_per_output: int
    n_outputs: int


def plan_steps(model: TrackModel, dt_limit: float | None = None) -> StepPlan:
    """Pick dt (explicit or ``auto``) and the output stride; refuse an unstable explicit dt."""
    solver_cfg = model.config.solver
    limit = analysis.stability_limit(model) if dt_limit is None else dt_limit
    interval = solver_cfg.output_interval
    if solver_cfg.dt == "auto":
        stride = max(1, math.ceil(interval / (solver_cfg.safety_fraction * limit)))
        dt = interval / stride
    else:
        dt = float(solver_cfg.dt)
        check_step(dt, limit, solver_cfg.allow_unstable)
        stride = round(interval / dt)
        if stride < 1 or abs(stride * dt - interval) > 1e-9 * interval:
            raise ValueError(
                f"solver.output_interval = {interval!r}: must be a whole multiple of solver.dt = {dt!r} (s)"
            )
    sensors.check_rates("sensors", model.config.sensors, dt)
    duration = model.auto_duration() if solver_cfg.duration == "auto" else float(solver_cfg.duration)
    n_outputs = max(1, math.ceil(duration / interval - 1e-9))
    return StepPlan(dt=dt, dt_limit=limit, steps_per_output=stride, n_outputs=n_outputs)


@dataclass
class RunResult:
    """States at the output times plus what was measured about the run."""

    model: TrackModel
    plan: StepPlan
    t: np.ndarray
    states: np.ndarray
    #: Rear axle position (m) per output; endless track: per output and wheel slot, in model
    #: coordinates, NaN for a slot off the modelled rail (see TrackModel.wheel_positions).
    rear_positions: np.ndarray
    wall_time_s: float
    separations: np.ndarray
    interior_separations: np.ndarray
    chattering: bool
    status: str
    message: str | None
    #: The extremes over every RK4 step boundary of the run (docs/MONITORING.md, "True peaks").
    extremes: Extremes
    #: Per sensor name, its samples (t, value) (docs/MONITORING.md, "Virtual sensors").
    sensors: dict[str, tuple[np.ndarray, np.ndarray]]
    derivatives: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.derivatives = response.derivatives(self.model, self.states, self.rear_positions)


def run(
    config: ModelConfig,
    progress: Callable[[int, int], None] | None = None,
    dt_limit: float | None = None,
) -> RunResult:
    """Integrate one configured run and return its sampled states."""
    model = TrackModel(config)
    plan = plan_steps(model, dt_limit)
    y0 = analysis.initial_state(model)
    start = config.vehicle.start_position + model.section_offset
    solver = RK4Solver(model, y0, plan.dt, plan.dt_limit, start, allow_unstable=config.solver.allow_unstable)
    # Endless track: trains follow each other (headway), wheels enter and leave at step boundaries.
    traffic = Traffic(solver, config.vehicle.headway) if model.endless else None
    advance = solver.advance if traffic is None else (lambda steps: traffic.advance(solver, steps))
    bank = SensorBank(model, config.sensors, plan.dt, solver.t) if config.sensors else None
    if bank is not None:  # the solver's steps record the ones holding sample times (sensing.py)
        bank.attach(solver)
    n = plan.n_outputs
    states = np.empty((n + 1, y0.size))
    positions = np.empty((n + 1,) + np.shape(solver.position))
    times = np.empty(n + 1)
    states[0], positions[0], times[0] = solver.y, solver.position, solver.t
    taken = 0
    tic = time.perf_counter()
    for i in range(1, n + 1):
        if solver.status != "running":  # out of the envelope from the start (a track too soft for the load)
            break
        advance(plan.steps_per_output)
        states[i], positions[i], times[i] = solver.y, solver.position, solver.t
        taken = i
        if progress is not None:
            progress(i, n)
        if solver.status != "running":
            break
    wall = time.perf_counter() - tic
    solver.fold_state()
    keep = taken + 1
    return RunResult(
        model=model, plan=plan, t=times[:keep], states=states[:keep], rear_positions=positions[:keep],
        wall_time_s=wall, separations=solver.separations, interior_separations=solver.interior_separations,
        chattering=solver.chattering,
        status=solver.status, message=solver.message, extremes=solver.extremes,
        sensors=bank.series() if bank is not None else {},
    )


def channels(result: RunResult) -> dict[str, np.ndarray]:
    """The timeseries.npz channels (SI units, positive down); mid clip/bearing have one column each."""
    model, y, dy, s = result.model, result.states, result.derivatives, result.rear_positions
    mid = model.midpoint
    out: dict[str, np.ndarray] = {
        "t": result.t,
        "rear_axle_position": s,
        "midpoint_rail_deflection": response.rail_deflection(model, y, mid),
        "midpoint_rail_velocity": response.rail_velocity(model, y, mid),
        "midpoint_rail_acceleration": response.rail_velocity(model, dy, mid),
        "contact_force": response.contact_forces(model, y, s),
        # Under each wheel (m, > 0 lowers the contact point): rail irregularity r(x_j) and wheel defect f_j.
        "wheel_irregularity": model.irregularity_at(model.wheel_positions(s)),
        "wheel_defect": model.wheel_defect_at(model.wheel_positions(s)),
    }
    if model.endless:  # along the section (m): the first train's rear axle, and every wheel slot (NaN off the rail)
        v = model.config.vehicle
        out["rear_axle_position"] = v.start_position + v.speed * (result.t - result.t[0])
        out["wheel_position"] = model.to_section(s)
    z_body, z_wheel = response.vehicle_coordinates(model, y)
    out["sprung_mass_deflection"] = z_body
    out["sprung_mass_acceleration"] = response.vehicle_coordinates(model, response.rates(model, dy))[0]
    out["wheel_deflection"] = z_wheel
    if model.vehicle_kind == analysis.HALF_CAR:
        # Per car: carbody bounce, pitch; rear and front bogie bounce, pitch (response.BODY_STATE_LABELS).
        # Endless: a row per car of every wheel slot, NaN for a car with no wheel on the section.
        out["body_state"] = response.body_coordinates(model, y, s)
        out["body_state_acceleration"] = response.body_coordinates(model, response.rates(model, dy), s)
    if model.is_floating_slab:
        x_probe = model.bearing_x[model.mid_bearings]
        out["mid_slab_x"] = model.to_section(x_probe)
        out["mid_slab_deflection"] = response.slab_deflection(model, y, x_probe)
        out["mid_slab_velocity"] = response.slab_velocity(model, y, x_probe)
        out["mid_slab_acceleration"] = response.slab_velocity(model, dy, x_probe)
        out["mid_clip_x"] = model.to_section(model.clip_x[model.mid_clips])
        out["mid_clip_force"] = response.clip_forces(model, y)[..., model.mid_clips]
        out["mid_bearing_x"] = model.to_section(model.bearing_x[model.mid_bearings])
        out["mid_bearing_force"] = response.bearing_forces(model, y)[..., model.mid_bearings]
    for name, (t, value) in result.sensors.items():
        out[f"sensors/{name}/t"], out[f"sensors/{name}/value"] = t, value
    return out


def summary(result: RunResult, ch: dict[str, np.ndarray] | None = None) -> dict:
    """summary.json (docs/MODEL.md, Offline runs; the excitation keys: docs/EXCITATION.md).

    Every peak is the extreme over every RK4 step boundary of the run (:attr:`RunResult.extremes`,
    tracked in the compiled loop), whatever ``solver.output_interval`` is (docs/MONITORING.md).
    """
    model, plan, ext = result.model, result.plan, result.extremes
    ch = channels(result) if ch is None else ch
    simulated = float(result.t[-1] - result.t[0])
    out: dict = {
        "midpoint_rail_deflection_max": float(ext.max(ext.midpoint)[0]),
        "midpoint_rail_deflection_time": float(ext.time_of_max(ext.midpoint)[0]),
    }
    if model.is_floating_slab:
        static = analysis.static_rail_deflection(model, result.rear_positions, model.midpoint)
        static_max = float(static.max())
        p_static = model.static_wheel_load
        clips_max, clips_min = ext.max(ext.clips), ext.min(ext.clips)
        bearings_max, bearings_min = ext.max(ext.bearings), ext.min(ext.bearings)
        # eq. 14 over the middle half of the rail (the section): at the ends the simply supported rail
        # (and a wheel arriving from rigid ground) give transients that are the model's, not the track's.
        p_max = float(ext.max(ext.contact_interior).max(initial=-np.inf))
        out.update(
            static_midpoint_rail_deflection_max=static_max,
            # eq. 13; undefined (None) for a run in which no axle came near enough to deflect the midpoint.
            impact_factor=(out["midpoint_rail_deflection_max"] - static_max) / static_max if static_max > 0 else None,
            contact_force_increase_rate=(p_max - p_static) / p_static * 100.0,  # eq. 14, percent
            mid_clip_force_max=float(clips_max[model.mid_clips].max()),
            mid_clip_force_min=float(clips_min[model.mid_clips].min()),
            mid_bearing_force_max=float(bearings_max[model.mid_bearings].max()),
            contact_force_max=p_max,
            # Endless: over the whole run of every wheel on the section (its lead zones are the method's, not the track's).
            contact_force_max_whole_run=float(ext.max(ext.contact_section if model.endless else ext.contact).max(initial=-np.inf)),
            static_contact_force=p_static,
            # Per wheel of a train (endless: over its wheel slots), while in the middle half of the section.
            contact_force_max_each=[float(v) if np.isfinite(v) else None for v in
                                    ext.max(ext.contact_interior).reshape(-1, model.wheels_per_train).max(axis=0)],
            contact_force_min_each=[float(v) if np.isfinite(v) else None for v in
                                    ext.min(ext.contact_interior).reshape(-1, model.wheels_per_train).min(axis=0)],
            # Per component of the section (section coordinates), over the whole run.
            clip_x=[float(v) for v in model.to_section(model.clip_x[model.section_clips])],
            clip_force_max_each=[float(v) for v in clips_max[model.section_clips]],
            clip_force_min_each=[float(v) for v in clips_min[model.section_clips]],
            bearing_x=[float(v) for v in model.to_section(model.bearing_x[model.section_bearings])],
            bearing_force_max_each=[float(v) for v in bearings_max[model.section_bearings]],
            bearing_force_min_each=[float(v) for v in bearings_min[model.section_bearings]],
        )
        if model.endless:
            out["contact_force_max_modelled_rail"] = float(ext.max(ext.contact).max(initial=-np.inf))
    if model.vehicle_kind == analysis.SPRUNG_MASS:
        out["sprung_mass_acceleration_max_abs"] = float(max(ext.max(ext.sprung).max(), -ext.min(ext.sprung).min()))
    if model.vehicle_kind == analysis.HALF_CAR:
        # Ride quality is read on the carbody: its vertical acceleration at the centre, every car (endless:
        # at the output samples, of the cars on the section; the kernel does not know which those are).
        sampled = float(np.nanmax(np.abs(ch["body_state_acceleration"][..., 0]), initial=0.0))
        tracked = max(ext.max(ext.carbody).max(initial=0.0), -ext.min(ext.carbody).min(initial=0.0))
        out["carbody_acceleration_max_abs"] = sampled if model.endless else float(tracked)
    out["cars"], out["wheels"] = model.n_cars, model.n_wheels
    if model.config.sensors:
        out["sensor_bands"] = sensor_bands(result.sensors, model.config.sensors)
    out.update(contact_check(result, ch))
    n_steps = (len(result.t) - 1) * plan.steps_per_output
    out.update(
        dt=plan.dt,
        dt_limit=plan.dt_limit,
        steps=n_steps,
        simulated_time_s=simulated,
        wall_time_s=result.wall_time_s,
        real_time_factor=simulated / result.wall_time_s if result.wall_time_s > 0 else float("inf"),
        step_cost_us=result.wall_time_s / max(n_steps, 1) * 1e6,
        status=result.status,
        message=result.message,
        contact_separations=[int(v) for v in result.separations],
        contact_separations_interior=[int(v) for v in result.interior_separations],
        contact_chatter=result.chattering,
        config=model.config.to_dict(),
    )
    return out


def contact_check(result: RunResult, ch: dict[str, np.ndarray]) -> dict:
    """Contact law, excitation under each wheel, and the stability limit re-checked at the peak contact force.

    The limit of :func:`plan_steps` assumes the tangent stiffness at the static load; a peak above
    it lowers the limit by up to (P_peak / P0)^(1/6).  ``contact_peak_dt_limit`` is the limit at the
    peak force; ``contact_peak_stable`` whether dt stayed within it.  Linear contact: the same limit.
    """
    model, plan = result.model, result.plan
    out: dict = {"contact_law": model.config.contact.law}
    if model.vehicle_kind not in (analysis.EIGHTH_CAR, analysis.HALF_CAR):
        return out
    # The excitation under each wheel over the run (m, per wheel).
    out.update(wheel_irregularity_min=[float(v) for v in ch["wheel_irregularity"].min(axis=0)],
               wheel_irregularity_max=[float(v) for v in ch["wheel_irregularity"].max(axis=0)],
               wheel_defect_max=[float(v) for v in ch["wheel_defect"].max(axis=0)])
    ext = result.extremes
    peak = float(ext.max(ext.contact).max(initial=0.0))
    out["contact_force_peak_assumed"] = float(model.static_wheel_load)
    if model.contact_law == HERTZ and peak > model.static_wheel_load:
        limit = analysis.stability_limit(model, contact_load=peak)
    else:
        limit = plan.dt_limit
    out.update(contact_peak_dt_limit=float(limit), contact_peak_stable=bool(plan.dt <= limit))
    return out


def snapshots(result: RunResult, times: list[float]) -> dict[str, np.ndarray]:
    """Profiles along the track at the output times nearest to ``times`` (Fig. 13)."""
    model = result.model
    index = np.array([int(np.argmin(np.abs(result.t - t))) for t in times], dtype=int)
    y = result.states[index]
    x = profile_x(model)
    xm = x + model.section_offset
    out = {"snapshot_t": result.t[index], "profile_x": x, "rail_profile": response.rail_deflection(model, y, xm)}
    if model.is_floating_slab:
        out.update(
            slab_profile=response.slab_deflection(model, y, xm),
            clip_x=model.to_section(model.clip_x[model.section_clips]),
            clip_force_profile=response.clip_forces(model, y)[..., model.section_clips],
        )
    return out
