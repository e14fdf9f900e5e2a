"""The kernel as it was at a given commit, loaded beside the current one, for side-by-side timing.

``load(commit)`` takes ``fst_ros/model/kernel.py``, ``kernel_data.py`` and ``wheel_kernel.py`` of that
commit (``git show``), imports them as modules of ``fst_ros.model`` under names of their own (their other
relative imports then resolve to today's forces, defects and irregularity, which the kernel rewrite did not
touch) and returns the kernel; ``BeforeSolver(module, model, ...)`` steps a model with that kernel's
``rk4_advance``, its kernel data built from today's model (the fields both versions share, plus the old
clip table), tracking the same extremes as today's solver.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from fst_ros.model import modes
from fst_ros.model.peaks import Extremes
from fst_ros.model.system import TrackModel

#: The default 'before': the last commit, so a kernel change in the work tree is timed against what it changes.
#: (docs/PERFORMANCE.md's before/after table was measured against 7b6c347, the kernel before the mirror-split
#: rewrite, in a history that was recommitted since; that commit is no longer in this repository.)
BEFORE = "HEAD"
ROOT = Path(__file__).resolve().parents[1]
_PARTS = ("kernel_data", "wheel_kernel", "clip_kernel", "kernel")  # in import order


#: ``load(WORK_TREE)``: the work tree's kernel, loaded the same way as a commit's, so that the two sides of a
#: before/after comparison are compiled and called alike (the package's own kernel, called through RK4Solver,
#: measured 3-8 % slower than the same source loaded here, on paper_fst: code placement, not the kernel).
WORK_TREE = "worktree"


def load(commit: str = BEFORE):
    """The module ``fst_ros/model/kernel.py`` of ``commit`` (with its kernel_data and wheel_kernel), or of the
    work tree for :data:`WORK_TREE`."""
    prefix = f"_before_{commit}_"
    name = f"fst_ros.model.{prefix}kernel"
    if name in sys.modules:
        return sys.modules[name]
    # numba's cache keys on the file: a folder of its own per commit.
    folder = Path(tempfile.gettempdir()) / f"fst_ros_kernel_{commit}"
    folder.mkdir(exist_ok=True)
    module = None
    for part in _PARTS:
        if commit == WORK_TREE:
            source = (ROOT / "fst_ros" / "model" / f"{part}.py").read_text()
        else:
            shown = subprocess.run(["git", "show", f"{commit}:fst_ros/model/{part}.py"], cwd=ROOT,
                                   capture_output=True, text=True)
            if shown.returncode != 0 and part == "clip_kernel":
                continue  # a commit from before the clip coupling had a module of its own
            shown.check_returncode()
            source = shown.stdout
        for other in _PARTS:
            source = source.replace(f"from .{other} import", f"from .{prefix}{other} import")
        path = folder / f"{prefix}{part}.py"
        if not path.exists() or path.read_text() != source:
            path.write_text(source)
        spec = importlib.util.spec_from_file_location(f"fst_ros.model.{prefix}{part}", path)
        module = importlib.util.module_from_spec(spec)
        module.__package__ = "fst_ros.model"
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    return module


def kernel_data(module, model: TrackModel, wheel_table: np.ndarray):
    """``module.KernelData`` for ``model``: today's fields where the old kernel has them, its clip table else."""
    today = model.kernel_data._replace(wheel_table=wheel_table)._asdict()
    fields = {}
    if "clip_phi_split" in module.KernelData._fields:  # the mirror-split kernel (before the half-shift quads)
        sign = modes.rail_mirror_signs(model.n_rail_modes, model.rail_periodic)
        order = np.concatenate([np.flatnonzero(sign > 0), np.flatnonzero(sign < 0)]).astype(np.int64)
        today["rail_mode_order"] = order
        today["clip_phi_split"] = np.ascontiguousarray(model.clip_phi[: (len(model.clip_x) + 1) // 2][:, order].T)
        today["n_mirror_even"] = int((sign > 0).sum())
    for name in module.KernelData._fields:
        if name in today:
            fields[name] = today[name]
        elif name == "clip_phi_half":
            fields[name] = np.ascontiguousarray(model.clip_phi[: (len(model.clip_x) + 1) // 2])
        elif name == "rail_mode_sign":
            fields[name] = modes.rail_mirror_signs(model.n_rail_modes, model.rail_periodic)
        else:
            raise KeyError(f"the kernel of the benchmark's 'before' commit has a field {name!r} today's model lacks")
    return module.KernelData(**fields)


class BeforeSolver:
    """RK4 steps of ``model`` with the old kernel: the state, the rear position and a wheel table of its own."""

    def __init__(self, module, model: TrackModel, y0: np.ndarray, dt: float, rear_position: float,
                 wheel_table: np.ndarray | None = None):
        self.module, self.model, self.dt = module, model, float(dt)
        self.y = np.array(y0, dtype=float)
        self.rear_position = float(rear_position)
        self.wheel_table = np.zeros((2, model.n_wheels)) if wheel_table is None else wheel_table
        self._data = kernel_data(module, model, self.wheel_table)
        n = self.y.size
        self._work = np.zeros((5, n))
        self._gen = np.zeros(model.n_scratch)  # at least the old kernel's scratch
        self._phi = np.zeros((model.n_wheels, model.n_rail_modes))
        self._dphi = np.zeros_like(self._phi)
        self._contact = np.zeros((3, model.n_wheels))
        self._counters = np.zeros((model.n_wheels, 2))
        self.extremes = Extremes(model)
        self.t = 0.0

    def advance(self, n_steps: int) -> int:
        self.rear_position = self.module.rk4_advance(
            self.y, self.rear_position, self.dt, int(n_steps), self._data, self._work, self._gen,
            self._phi, self._dphi, self._contact, self._counters, self.extremes.values, self.extremes.rail_probes,
            self.extremes.rate_index, self.t)
        self.t += n_steps * self.dt
        return int(n_steps)
