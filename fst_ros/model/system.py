"""The assembled train/track system: layout, modal data and linear matrices.

:class:`TrackModel` turns a validated :class:`~fst_ros.model.config.ModelConfig`
into the geometry (clip, bearing and slab positions, docs/MODEL.md), the
modal quantities of eq. 2-6, the compiled kernel's data and, for the static
solution and the stability limit, the linear matrices ``M u'' + C u' + K u = f``
of the same equations with every wheel in contact.  The contact law, the irregularity and
the wheel flats are its wheel-rail side, in :mod:`fst_ros.model.excitation_model`.  Units SI, positive down.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from . import faults, modes
from .config import ModelConfig, rail_length, train_axle_offsets
from .excitation_model import WheelRailExcitation
from .kernel import EIGHTH_CAR, ENDLESS, HALF_CAR, HALF_CAR_DOF, MOVING_FORCE, SIMPLY_SUPPORTED, SPRUNG_MASS, KernelData
from .matrices import LinearMatrices

VEHICLE_KINDS = {"eighth_car": EIGHTH_CAR, "sprung_mass": SPRUNG_MASS, "moving_force": MOVING_FORCE, "half_car": HALF_CAR}
#: Endless track: the closest the front axles of two successive trains may be (m), for trains of one axle.
MIN_TRAIN_PITCH = 1.0


def _support_positions(n_slabs: int, pitch: float, spacing: float) -> np.ndarray:
    """Clips (or bearings) uniformly at (i + 1/2) * spacing along the rail (docs/MODEL.md, Geometry)."""
    count = int(round(n_slabs * pitch / spacing))
    return (np.arange(count) + 0.5) * spacing


class TrackModel(LinearMatrices, WheelRailExcitation):
    """Geometry, modal data and matrices of one configuration (immutable)."""

    def __init__(self, config: ModelConfig):
        self.config = config
        track, vehicle = config.track, config.vehicle
        #: The published section: its length l (m) and where it starts on the modelled rail (m).
        self.section_length = rail_length(config)
        self.endless = track.boundary == "endless"
        # Endless (docs/ENDLESS.md): the modelled rail is the section plus lead_slabs slabs on each side,
        # closed on itself (a ring, periodic rail modes), with 1 + 2 N modes such that the shortest
        # modelled wavelength, L / N, is that of the section's sine modes, 2 l / modes.
        lead = track.lead_slabs if self.endless else 0
        self.section_offset = lead * track.slab_pitch if self.endless else 0.0
        self.length = self.section_length + 2.0 * self.section_offset
        #: Whether the rail modes are the ring's periodic basis (endless) or eq. 2's sines (modes.py).
        self.rail_periodic = self.endless
        self.n_rail_modes = (
            1 + 2 * int(round(track.rail.modes * self.length / (2.0 * self.section_length))) if self.endless
            else track.rail.modes
        )
        rail = track.rail
        self.rail_modal_mass = rail.mass_per_length * self.length / 2.0
        self.rail_omega2 = modes.rail_omega_squared(
            rail.youngs_modulus, rail.second_moment, rail.mass_per_length, self.length, self.n_rail_modes,
            self.rail_periodic,
        )
        self.is_floating_slab = track.kind == "floating_slab"
        if self.is_floating_slab:
            slab = track.slab
            self.n_slabs = track.n_slabs + 2 * lead
            self.n_slab_modes = slab.modes
            joint = track.slab_pitch - slab.length
            self.slab_start = np.arange(self.n_slabs) * track.slab_pitch + 0.5 * joint
            self.slab_omega2 = modes.slab_omega_squared(
                slab.youngs_modulus, slab.second_moment, slab.mass, slab.length, slab.modes
            )
            self.clip_x = _support_positions(self.n_slabs, track.slab_pitch, track.clip.spacing)
            self.bearing_x = _support_positions(self.n_slabs, track.slab_pitch, track.bearing.spacing)
            self.clip_slab = self._slab_of(self.clip_x, "clip")
            self.bearing_slab = self._slab_of(self.bearing_x, "bearing")
            self.clip_shape = modes.slab_mode_shapes(
                self.clip_x - self.slab_start[self.clip_slab], slab.length, slab.modes
            )
            self.bearing_shape = modes.slab_mode_shapes(
                self.bearing_x - self.slab_start[self.bearing_slab], slab.length, slab.modes
            )
            self.clips_per_slab = self._periodic(self.clip_slab, self.clip_shape, "clip")
            self.bearings_per_slab = self._periodic(self.bearing_slab, self.bearing_shape, "bearing")
        else:
            self.n_slabs, self.n_slab_modes = 0, 1
            self.clips_per_slab = self.bearings_per_slab = 0
            self.slab_start = np.zeros(0)
            self.slab_omega2 = np.zeros(1)
            self.clip_x = self.bearing_x = np.zeros(0)
            self.clip_slab = self.bearing_slab = np.zeros(0, dtype=np.int64)
            self.clip_shape = self.bearing_shape = np.zeros((0, 1))
        self.clip_phi = self.rail_shapes(self.clip_x).reshape(
            len(self.clip_x), self.n_rail_modes
        )
        if not np.allclose(self.clip_x[::-1], self.length - self.clip_x, rtol=0, atol=1e-9):
            raise ValueError("the clips must lie symmetrically about the rail's midpoint (the kernel pairs mirror clips)")
        self.vehicle_kind = VEHICLE_KINDS[vehicle.kind]
        #: The axles of one train, from its rear axle (m): every car's, rear car first (docs/VEHICLES.md).
        self.train_offsets = np.asarray(train_axle_offsets(vehicle), dtype=float)
        self.wheels_per_train = len(self.train_offsets)
        self.n_cars = vehicle.cars
        self.wheels_per_car = len(vehicle.axle_offsets)
        if self.endless:
            # Wheels enter the modelled rail at entry_x and leave it at exit_x (model coordinates); trains
            # use wheel slots in turn, as many as can be between the two at the closest spacing allowed.
            self.entry_x = float(track.entry_distance)
            self.exit_x = self.length - float(track.entry_distance)
            span = float(self.train_offsets.max())
            self.min_train_pitch = max(span, MIN_TRAIN_PITCH)
            self.n_train_slots = int(np.floor((self.exit_x - self.entry_x + span) / self.min_train_pitch)) + 2
        else:
            self.entry_x, self.exit_x = 0.0, self.length
            self.min_train_pitch = 0.0
            self.n_train_slots = 1
        self.wheel_offsets = np.tile(self.train_offsets, self.n_train_slots)
        self.n_wheels = len(self.wheel_offsets)
        #: Cars in the state: ``n_cars`` per train slot (one slot on the finite rail).
        self.n_car_slots = self.n_cars * self.n_train_slots
        #: Index of the car each wheel belongs to (0 = the rear car); on the endless track car c of slot k is
        #: k * n_cars + c, the order of the half cars' vehicle DOFs (:meth:`half_car_dof`).
        self.wheel_car = np.repeat(np.arange(self.n_car_slots), self.wheels_per_car)
        self.section_clips = self._in_section(self.clip_x)
        self.section_bearings = self._in_section(self.bearing_x)
        self.section_slabs = self._in_section(self.slab_start)
        self.n_track_dof = self.n_rail_modes + self.n_slabs * self.n_slab_modes
        if self.vehicle_kind == HALF_CAR:
            a = np.asarray(vehicle.axle_offsets, dtype=float)
            bogies = np.array([a[:2].mean(), a[2:].mean()])
            #: Half car: bogie centres ahead of the carbody centre, and each axle ahead of its bogie centre (m).
            self.bogie_arms = bogies - bogies.mean()
            self.axle_arms = a - np.repeat(bogies, 2)
            self.n_dof = self.n_track_dof + HALF_CAR_DOF * self.n_car_slots
        else:
            self.bogie_arms, self.axle_arms = np.zeros(2), np.zeros(4)
            dof_per_wheel = {EIGHTH_CAR: 2, SPRUNG_MASS: 1, MOVING_FORCE: 0}[self.vehicle_kind]
            self.n_dof = self.n_track_dof + dof_per_wheel * self.n_wheels
        #: Length of the kernel's scratch vector (see kernel.rhs) (generalised forces, combined modes, clip loads, ...).
        self.n_scratch = (2 * self.n_track_dof + self.n_rail_modes + len(self.clip_x) + 2 * ((len(self.clip_x) + 1) // 2)
                          + 4 * self.n_slabs + 8 * self.n_wheels + len(self.bearing_x) + 4 * (len(self.clip_x) // 4))
        self.rail_slice = slice(0, self.n_rail_modes)
        self.slab_slice = slice(self.n_rail_modes, self.n_track_dof)
        self.vehicle_slice = slice(self.n_track_dof, self.n_dof)
        self.midpoint = 0.5 * self.length  # the section's midpoint too: the lead zones are equal
        self.mid_clips = self._nearest(self.clip_x, self.midpoint)
        self.mid_bearings = self._nearest(self.bearing_x, self.midpoint)

    # ----------------------------------------------------------------- rail modes
    def rail_shapes(self, x: np.ndarray | float) -> np.ndarray:
        """Rail mode shapes phi_k at model positions ``x`` (eq. 2, or the endless ring's), ``shape(x) + (nr,)``."""
        return modes.rail_mode_shapes(np.asarray(x, dtype=float), self.length, self.n_rail_modes, self.rail_periodic)

    def rail_slopes(self, x: np.ndarray | float) -> np.ndarray:
        """d phi_k / dx (1/m) at model positions ``x``, ``shape(x) + (nr,)``."""
        return modes.rail_mode_slopes(np.asarray(x, dtype=float), self.length, self.n_rail_modes, self.rail_periodic)

    # ----------------------------------------------------------------- geometry
    def _in_section(self, x: np.ndarray) -> np.ndarray:
        """Indices of the supports at ``x`` (model coordinates) that lie on the published section."""
        return np.flatnonzero((x > self.section_offset) & (x < self.section_offset + self.section_length))

    def to_section(self, x: np.ndarray | float) -> np.ndarray:
        """Model coordinate -> section coordinate (m): the section starts at 0 (the same in finite mode)."""
        return np.asarray(x, dtype=float) - self.section_offset

    def on_section(self, x: np.ndarray) -> np.ndarray:
        """Whether model positions lie on the section (False for NaN)."""
        x = np.asarray(x, dtype=float)
        return (x > self.section_offset) & (x < self.section_offset + self.section_length)

    def on_model(self, x: np.ndarray) -> np.ndarray:
        """Whether wheels at model positions x load the modelled rail (False for NaN: a wheel off it)."""
        x = np.asarray(x, dtype=float)
        if self.endless:
            return (x >= self.entry_x) & (x < self.exit_x)
        return (x > 0) & (x < self.length)

    def train_positions(self, rear_position: float) -> np.ndarray | float:
        """The wheel positions of a model state with one train, its rear axle at ``rear_position`` (model coordinates).

        Finite rail: the rear axle's position itself (the kernel's ``s``).  Endless: per wheel slot,
        the first slot holding the train, NaN for every wheel not on the modelled rail.
        """
        if not self.endless:
            return float(rear_position)
        x = np.full(self.n_wheels, np.nan)
        x[: self.wheels_per_train] = rear_position + self.train_offsets
        return np.where(self.on_model(x), x, np.nan)

    def initial_position(self) -> np.ndarray | float:
        """:meth:`train_positions` of the configured start (``vehicle.start_position``, a section coordinate)."""
        return self.train_positions(self.config.vehicle.start_position + self.section_offset)

    def locate_on_slabs(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For rail positions x (m): the slab under each, the slab-local position, and whether x is on it (not in a joint)."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        index = np.clip(np.floor(x / self.config.track.slab_pitch).astype(np.int64), 0, self.n_slabs - 1)
        local = x - self.slab_start[index]
        inside = (local >= -1e-12) & (local <= self.config.track.slab.length + 1e-12)
        return index, local, inside

    def _slab_of(self, x: np.ndarray, what: str) -> np.ndarray:
        index, _, inside = self.locate_on_slabs(x)
        if not inside.all():
            raise ValueError(f"{what} at x = {x[~inside][0]:g} m falls in a slab joint; change its spacing")
        return index

    def _periodic(self, slab_index: np.ndarray, shapes: np.ndarray, what: str) -> int:
        """Supports per slab; every slab must carry them at the same local positions."""
        per_slab = len(slab_index) // self.n_slabs
        expected = np.repeat(np.arange(self.n_slabs), per_slab)
        if len(slab_index) != per_slab * self.n_slabs or not np.array_equal(slab_index, expected) or not np.allclose(
            shapes, np.tile(shapes[:per_slab], (self.n_slabs, 1)), atol=1e-9
        ):
            raise ValueError(f"every slab must carry the same {what}s at the same positions")
        return per_slab

    def slab_dof(self, slab: np.ndarray | int, mode: np.ndarray | int) -> np.ndarray | int:
        """Index in u of slab mode ``mode`` of slab ``slab`` (mode-major storage)."""
        return self.n_rail_modes + np.asarray(mode) * self.n_slabs + np.asarray(slab)

    @staticmethod
    def _nearest(x: np.ndarray, target: float) -> np.ndarray:
        if len(x) == 0:
            return np.zeros(0, dtype=np.int64)
        distance = np.abs(x - target)
        return np.flatnonzero(distance <= distance.min() + 1e-9)

    def wheel_positions(self, rear_position: float | np.ndarray) -> np.ndarray:
        """Axle positions x_pj (m), eq. 1; shape ``(..., n_wheels)``.

        Endless track: the position of a state is already per wheel (NaN off the modelled rail), returned as is.
        """
        if self.endless:
            return np.asarray(rear_position, dtype=float)
        return np.add.outer(rear_position, self.wheel_offsets)

    @property
    def static_wheel_load(self) -> float:
        """Static load per axle (N): the 1/8 car's weight, the sprung weight or the moving force.

        A half car's carbody rests on its bogies at their centres, whose mean is the carbody's
        centre, and each bogie on its axles likewise: every axle carries a quarter of the half
        car's weight, (W_car/2 / 4 + M_b/2 / 2 + m_w) g, whatever the axle spacings.
        """
        v, g = self.config.vehicle, self.config.gravity
        if self.vehicle_kind == HALF_CAR:
            return (v.carbody_mass / 8.0 + v.bogie_mass / 4.0 + v.wheel_mass) * g
        if self.vehicle_kind == EIGHTH_CAR:
            return (v.sprung_mass + v.wheel_mass) * g
        if self.vehicle_kind == SPRUNG_MASS:
            return v.sprung_mass * g
        return v.force if v.force is not None else (v.sprung_mass + v.wheel_mass) * g

    def passage_duration(self) -> float:
        """Time (s) until the front axle reaches the rail end x = l (endless: the section's end)."""
        v = self.config.vehicle
        return (self.section_length - v.start_position - self.train_offsets.max()) / v.speed

    def auto_duration(self) -> float:
        """``solver.duration: auto`` (s): on the finite rail until the front axle reaches its end x = l
        (:meth:`passage_duration`); on the endless line, which has no end, until the whole train has crossed
        the section: its rear axle at the section's end."""
        if not self.endless:
            return self.passage_duration()
        v = self.config.vehicle
        return (self.section_length - v.start_position) / v.speed

    # ------------------------------------------------------------ kernel data
    @cached_property
    def kernel_data(self) -> KernelData:
        c = self.config
        v = c.vehicle
        # The rail modes as the clip tables order them (KernelData, kernel.rhs): the pair modes with
        # phi_k(l - x) = +phi_k(x), then -phi_k(x); then the quad modes by (mirror, shift) sign; each in mode order.
        sign = modes.rail_mirror_signs(self.n_rail_modes, self.rail_periodic)
        shift = modes.rail_shift_signs(self.n_rail_modes, self.rail_periodic)
        n_clips = len(self.clip_x)
        half = n_clips // 2
        # The quad split only when every mode takes it (the ring's Fourier basis): on the sine basis only the even
        # modes do, and their four short passes cost what they save (benchmarks/rtf.py, docs/PERFORMANCE.md).
        symmetric = (n_clips % 4 == 0 and n_clips > 0 and bool((shift != 0).all()) and np.allclose(
            self.clip_x[half:] - self.clip_x[:half], 0.5 * self.length, rtol=0, atol=1e-9))
        if not symmetric:
            shift = np.zeros_like(shift)
        classes = [(sign > 0) & (shift == 0), (sign < 0) & (shift == 0)]
        classes += [(sign == m) & (shift == t) for m in (1.0, -1.0) for t in (1.0, -1.0)]
        order = np.ascontiguousarray(np.concatenate([np.flatnonzero(c) for c in classes]), dtype=np.int64)
        n_pair = int(classes[0].sum() + classes[1].sum())
        quad_classes = np.ascontiguousarray(np.cumsum([0] + [int(c.sum()) for c in classes[2:]]), dtype=np.int64)
        pair_table = self.clip_phi[: (n_clips + 1) // 2][:, order[:n_pair]].T
        quad_table = self.clip_phi[: n_clips // 4][:, order[n_pair:]].T if n_pair < self.n_rail_modes else np.zeros((0, 0))
        return KernelData(
            rail_omega2=np.ascontiguousarray(self.rail_omega2),
            rail_inv_modal_mass=1.0 / self.rail_modal_mass,
            length=float(self.length),
            slab_omega2=np.ascontiguousarray(self.slab_omega2),
            slab_inv_mass=1.0 / c.track.slab.mass,
            n_slabs=int(self.n_slabs),
            n_clips=len(self.clip_x),
            clip_phi_pair=np.ascontiguousarray(pair_table),
            clip_phi_quad=np.ascontiguousarray(quad_table),
            rail_mode_order=order,
            n_pair_even=int(classes[0].sum()),
            quad_classes=quad_classes,
            clip_phi=np.ascontiguousarray(self.clip_phi),
            rail_periodic=self.rail_periodic,
            contact_flexibility=float(self.contact_flexibility),
            clip_shape=np.ascontiguousarray(self.clip_shape[: self.clips_per_slab]),
            clip_stiffness=float(c.track.clip.stiffness),
            clip_damping=float(c.track.clip.damping),
            bearing_shape=np.ascontiguousarray(self.bearing_shape[: self.bearings_per_slab]),
            bearing_stiffness=float(c.track.bearing.stiffness),
            bearing_damping=float(c.track.bearing.damping),
            vehicle_kind=int(self.vehicle_kind),
            wheel_offsets=np.ascontiguousarray(self.wheel_offsets),
            speed=float(v.speed),
            sprung_mass=float(v.sprung_mass),
            wheel_mass=float(v.wheel_mass),
            suspension_stiffness=float(v.suspension_stiffness),
            suspension_damping=float(v.suspension_damping),
            contact_stiffness=float(c.contact.stiffness),
            axle_force=float(self.static_wheel_load if self.vehicle_kind == MOVING_FORCE else 0.0),
            gravity=float(c.gravity),
            boundary=ENDLESS if self.endless else SIMPLY_SUPPORTED,
            wheel_table=np.zeros((2, self.n_wheels)),
            section_start=float(self.section_offset),
            section_length=float(self.section_length),
            carbody_mass=0.5 * float(v.carbody_mass),
            carbody_pitch_inertia=0.5 * float(v.carbody_pitch_inertia),
            bogie_mass=0.5 * float(v.bogie_mass),
            bogie_pitch_inertia=0.5 * float(v.bogie_pitch_inertia),
            secondary_stiffness=float(v.secondary_stiffness),
            secondary_damping=float(v.secondary_damping),
            bogie_arms=np.ascontiguousarray(self.bogie_arms, dtype=float),
            axle_arms=np.ascontiguousarray(self.axle_arms, dtype=float),
            **self._excitation_data(),
            **self._fault_data(),
        )

    # ------------------------------------------------------------ degraded supports
    @cached_property
    def support_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """(clip, bearing) factors, each (2, count): row 0 on the stiffness, row 1 on the damping of every
        clip (bearing) of the modelled rail, from ``track.faults`` (section x; the lead zones of an endless
        track are healthy), 1 where healthy."""
        entries = self.config.track.faults
        return (faults.factors(entries, "clip", self.to_section(self.clip_x)),
                faults.factors(entries, "bearing", self.to_section(self.bearing_x)))

    @property
    def faulted(self) -> bool:
        """Whether any clip or bearing is degraded (a factor other than 1)."""
        clips, bearings = self.support_factors
        return bool((clips != 1.0).any() or (bearings != 1.0).any())

    @cached_property
    def clip_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(Kp_i, Cp_i) of every clip (N/m, N s/m): ``track.clip`` times its factors."""
        clip, (factors, _) = self.config.track.clip, self.support_factors
        return clip.stiffness * factors[0], clip.damping * factors[1]

    @cached_property
    def bearing_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(Kb_i, Cb_i) of every bearing (N/m, N s/m): ``track.bearing`` times its factors."""
        bearing, (_, factors) = self.config.track.bearing, self.support_factors
        return bearing.stiffness * factors[0], bearing.damping * factors[1]

    def _fault_data(self) -> dict:
        """The kernel's fault fields (see :class:`KernelData`)."""
        (clips, _), (kb, cb) = self.support_factors, self.bearing_coefficients
        mixed = np.flatnonzero(clips[0] != clips[1])
        extra = self.config.track.clip.damping * (clips[1, mixed] - clips[0, mixed])
        # Bearing i = slab * bearings_per_slab + b is stored at b * n_slabs + slab (the kernel's order).
        bearing_major = [x.reshape(self.n_slabs, self.bearings_per_slab).T.ravel() for x in (kb, cb)]
        data = np.concatenate([clips[0], *bearing_major, np.column_stack([mixed, extra]).ravel()])
        return dict(faulted=self.faulted, fault_data=np.ascontiguousarray(data, dtype=float), n_mixed_clips=len(mixed))
