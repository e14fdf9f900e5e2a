"""sim_node as a separate process, observed over real DDS from this process (docs/MODEL.md, ROS 2)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import end_process
from conftest import spin_until as wait_for

from fst_ros.model.ranges import PLAUSIBLE

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

STREAMS = {  # topic -> dim labels
    "rail/deflection": ("x",),
    "slab/deflection": ("x",),
    "clip/force": ("clip",),
    "bearing/force": ("bearing",),
    "wheel/contact_force": ("wheel",),
    "vehicle/state": ("wheel", "x|z_body|z_wheel|v_body|v_wheel|irregularity|wheel_defect"),
}
LAYOUTS = {"rail_x": ("x", "rail/deflection"), "slab_x": ("x", "slab/deflection"), "clip_x": ("clip", "clip/force"),
           "bearing_x": ("bearing", "bearing/force")}
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
TIMEOUT = 60.0  # first start compiles or loads the kernel and computes a 636x636 eigenproblem


class SimProcess:
    """sim_node in a subprocess; always ended by `stop` (SIGTERM, then SIGKILL)."""

    def __init__(self, venv_bin: Path, env: dict, tmp_path: Path, params: tuple[str, ...], params_file: Path | None):
        args = [str(venv_bin / "sim_node"), "--ros-args"]
        if params_file is not None:
            args += ["--params-file", str(params_file)]
        for p in params:
            args += ["-p", p]
        self.stderr_path = tmp_path / "sim_node.stderr"
        self._stderr = open(self.stderr_path, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(args, env=env, stdout=self._stderr, stderr=subprocess.STDOUT)

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str]:
        end_process(self.proc, sig)
        self._stderr.close()
        return self.proc.returncode, self.stderr_path.read_text()


class Probe:
    """A node in the test process recording everything fst_sim publishes."""

    def __init__(self, extra: tuple[str, ...] = (), depth: int = 10):
        """``extra``: more Float64MultiArray streams of fst_sim to record; ``depth``: the subscriptions' keep-last
        history, deep enough that this process stalling on a loaded machine loses nothing the test counts."""
        rclpy.init()
        self.node = rclpy.create_node("fst_sim_probe")
        self.last: dict[str, object] = {}
        self._set_client = None
        self.history: dict[str, list] = {name: [] for name in (*STREAMS, *extra, "clock", "diagnostics")}
        for name in (*STREAMS, *extra):
            self.node.create_subscription(Float64MultiArray, f"/fst_sim/{name}", self._recorder(name), depth)
        for name in LAYOUTS:
            self.node.create_subscription(Float64MultiArray, f"/fst_sim/layout/{name}", self._recorder(name, keep=False), LATCHED)
        self.node.create_subscription(Clock, "/clock", self._recorder("clock"), depth)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._recorder("diagnostics"), depth)

    def _recorder(self, name: str, keep: bool = True):
        def record(msg):
            self.last[name] = msg
            if keep:
                self.history[name].append((time.monotonic(), msg))
        return record

    def spin_until(self, predicate, timeout: float = TIMEOUT, what: str = "") -> None:
        wait_for(self.node, predicate, timeout, what)

    def wait_ready(self) -> None:
        self.spin_until(lambda: all(n in self.last for n in (*STREAMS, "clock", "diagnostics")), what="the first messages")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def call(self, srv_type, name: str, request):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=TIMEOUT), f"{name} not available"
        future = client.call_async(request)
        self.spin_until(future.done, 10.0, f"the answer of {name}")
        self.node.destroy_client(client)
        return future.result()

    def set_parameter(self, name: str, value) -> tuple[bool, str]:
        """One SetParameters call as `ros2 param set` makes it (a persistent client); (successful, reason)."""
        if self._set_client is None:
            self._set_client = self.node.create_client(SetParameters, "/fst_sim/set_parameters")
            assert self._set_client.wait_for_service(timeout_sec=TIMEOUT), "set_parameters not available"
        future = self._set_client.call_async(set_request({name: value}))
        self.spin_until(future.done, 10.0, f"the answer to {name} = {value!r}")
        result = future.result().results[0]
        return result.successful, result.reason

    def get_parameter(self, name: str) -> ParameterValue:
        return self.call(GetParameters, "/fst_sim/get_parameters", GetParameters.Request(names=[name])).values[0]

    def array(self, name: str) -> np.ndarray:
        return np.array(self.last[name].data)

    def sim_time(self) -> float:
        stamp = self.last["clock"].clock
        return stamp.sec + 1e-9 * stamp.nanosec

    def count(self, name: str) -> int:
        return len(self.history[name])

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def sim(ros_env, venv_bin, tmp_path):
    """Start sim_node with ``-p`` parameters; every process is stopped, the exit checked clean."""
    started: list[SimProcess] = []
    probe = Probe()

    def start(*params: str, params_file: Path | None = None, wait: bool = True) -> Probe:
        started.append(SimProcess(venv_bin, ros_env, tmp_path, params, params_file))
        if wait:
            probe.wait_ready()
        return probe

    yield start
    probe.close()
    for process in started:
        code, output = process.stop()
        print(output)  # shown by pytest when the test fails
        assert code == 0, output
        assert "Traceback" not in output, output


def parameter_value(value) -> ParameterValue:
    """A ParameterValue of the type ``value`` has in Python (None: NOT_SET), as the CLI and rclpy clients send them."""
    if value is None:
        return ParameterValue(type=ParameterType.PARAMETER_NOT_SET)
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    if isinstance(value, bytes):
        return ParameterValue(type=ParameterType.PARAMETER_BYTE_ARRAY, byte_array_value=[bytes([b]) for b in value])
    first = value[0]
    if isinstance(first, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY, bool_array_value=list(value))
    if isinstance(first, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=list(value))
    if isinstance(first, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=list(value))
    return ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY, string_array_value=list(value))


def set_request(values: dict) -> SetParameters.Request:
    return SetParameters.Request(parameters=[ParameterMsg(name=n, value=parameter_value(v)) for n, v in values.items()])


def diagnostic(probe: Probe) -> tuple[bytes, str, dict[str, str]]:
    status = probe.last["diagnostics"].status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def mean_after(probe: Probe, name: str, since: float, reduce) -> float:
    values = [reduce(np.array(msg.data)) for stamp, msg in probe.history[name] if stamp >= since]
    assert values, f"no {name} message after the change"
    return float(np.mean(values))


def test_streams_every_topic_in_real_time(sim):
    probe = sim("preset:=paper_fst")  # the paper's finite rail and one train on it (the default line is test_endless's)
    probe.spin_until(lambda: all(n in probe.last for n in LAYOUTS), what="the transient-local layouts")
    for name, labels in STREAMS.items():
        msg = probe.last[name]
        assert tuple(d.label for d in msg.layout.dim) == labels, name
        assert math.prod(d.size for d in msg.layout.dim) == len(msg.data), name
        assert np.isfinite(msg.data).all(), name
    for name, (label, stream) in LAYOUTS.items():
        x = probe.array(name)
        assert probe.last[name].layout.dim[0].label == label
        assert len(x) == probe.last[stream].layout.dim[0].size, name
        assert np.all(np.diff(x) > 0), name
    assert probe.last["wheel/contact_force"].layout.dim[0].size == 4
    assert len(probe.array("rail_x")) == 1041 and probe.array("rail_x")[-1] == pytest.approx(104.0)
    assert len(probe.array("clip_x")) == 160
    # The static state carries the train: contact forces near the static wheel load (67.38 kN).
    assert probe.array("wheel/contact_force")[1:].mean() == pytest.approx(67.38e3, rel=0.3)

    wall0, sim0, n0 = time.monotonic(), probe.sim_time(), probe.count("clock")
    probe.spin_for(5.0)
    wall1, sim1 = time.monotonic(), probe.sim_time()
    ratio = (sim1 - sim0) / (wall1 - wall0)
    stamps = [m.clock.sec + 1e-9 * m.clock.nanosec for _, m in probe.history["clock"]]
    assert np.all(np.diff(stamps) > 0), "/clock must advance monotonically"
    assert probe.count("clock") - n0 > 0.8 * 50 * 5, "publish_rate 50 Hz"
    level, message, values = diagnostic(probe)
    achieved = float(values["achieved_real_time_factor"])
    if level == DiagnosticStatus.WARN and "behind real time" in message:
        # A core too slow for the paper's 25 000 steps a second (a shared or throttled machine): the node must say
        # so, with the factor the stream shows, and its step cost must account for it; the stream keeps its
        # publish rate (above).
        assert ratio < 0.95 and achieved == pytest.approx(ratio, rel=0.15), (ratio, message)
        assert float(values["step_cost_us"]) * 1e-6 / float(values["dt_s"]) > 0.6, message
    else:
        assert ratio == pytest.approx(1.0, rel=0.05)
        assert level == DiagnosticStatus.OK and values["healthy"] == "true", message
        assert achieved == pytest.approx(1.0, rel=0.1)
    assert values["state"] == "running", message
    # paper_fst keeps the paper's 40 us step, under its RK4 stability limit (the wheel's contact spring: 84.5 us)
    assert float(values["dt_s"]) == pytest.approx(4e-5) and float(values["dt_limit_s"]) == pytest.approx(8.45e-5, rel=0.02)
    for key in ("step_cost_us", "passages", "sim_time_s", "substeps", "chattering"):
        assert key in values


def test_warns_when_the_machine_cannot_keep_pace(sim):
    probe = sim("real_time_factor:=50.0")
    probe.spin_until(lambda: diagnostic(probe)[0] == DiagnosticStatus.WARN, 15.0, "a WARN diagnostic")
    level, message, values = diagnostic(probe)
    achieved = float(values["achieved_real_time_factor"])
    assert 0.1 < achieved < 0.95 * 50
    assert "achieved" in message and f"{achieved:.3g}" in message
    assert np.isfinite(probe.array("rail/deflection")).all()


def test_live_kp_and_kb_changes_and_refusals(sim):
    # A slow train stays on the rail for the whole test; half real time leaves the node room on a loaded 2-core
    # machine, so what the storm takes from the stepping shows instead of the machine's own limit.
    probe = sim("preset:=paper_fst", "speed:=5.0", "real_time_factor:=0.5")

    def settle_and_measure(name: str, reduce) -> float:
        since = time.monotonic() + 0.5
        probe.spin_for(1.0)  # "within a second"
        return mean_after(probe, name, since, reduce)

    def set_kp_and_see_clip_forces_jump(value, ratio_test) -> None:
        """The clip force is Kp times a continuous compression: it jumps with Kp at the step boundary.

        The node publishes that set at once, possibly before the parameter answer reaches the
        test, so messages count from the moment the request is sent."""
        before, since = np.max(probe.array("clip/force")), time.monotonic()
        ok, reason = probe.set_parameter("kp", value)
        assert ok, reason
        probe.spin_until(lambda: any(ratio_test(np.max(m.data) / before) for t, m in probe.history["clip/force"] if t >= since),
                         1.0, "the clip forces to follow Kp")

    max_rail = settle_and_measure("rail/deflection", np.max)
    set_kp_and_see_clip_forces_jump(2.5e7, lambda ratio: ratio < 0.5)
    soft_rail = settle_and_measure("rail/deflection", np.max)
    assert soft_rail > 1.05 * max_rail, "softer clips: the rail deflects more"

    set_kp_and_see_clip_forces_jump(200_000_000, lambda ratio: ratio > 4.0)  # an integer for a double is accepted
    assert probe.get_parameter("kp").double_value == 2e8
    assert settle_and_measure("rail/deflection", np.max) < max_rail, "stiffer clips: the rail deflects less"

    slab = settle_and_measure("slab/deflection", np.max)
    ok, reason = probe.set_parameter("kb", 2.9e6)
    assert ok, reason
    assert settle_and_measure("slab/deflection", np.max) > 1.3 * slab, "softer bearings: the slab deflects more"

    count = probe.count("clip/force")
    # rclpy checks the range and read-only before the node's callback; the node words those refusals as its own.
    for value, words in ((-1.0e7, "kp = -1e+07: must be a finite number >= 1e+06 and <= 1e+10 N/m; plausible range (rail fastenings"),
                         (float("nan"), "kp = nan: must be a finite number >= 1e+06"), ("abc", "kp = 'abc': text that is not a number")):
        ok, reason = probe.set_parameter("kp", value)
        assert not ok and words in reason, reason
    assert probe.get_parameter("kp").double_value == 2e8
    ok, reason = probe.set_parameter("preset", "paper_validation")
    assert not ok and reason.startswith("preset = 'paper_validation': preset is read-only"), reason
    probe.spin_until(lambda: probe.count("clip/force") > count + 10, 5.0, "the stream to go on")
    assert np.isfinite(probe.array("clip/force")).all()
    assert diagnostic(probe)[2]["healthy"] == "true"


def test_in_range_values_out_of_the_envelope_give_error_with_the_cause_and_recover(sim, tmp_path):
    """kp and kb at the softest of their plausible ranges, each accepted: /diagnostics ERROR (state out_of_range)
    naming both by their parameter names; set back, the run goes on (no reset) and the level drops."""
    small = tmp_path / "small.yaml"
    small.write_text("track: {n_slabs: 20, rail: {modes: 20}}\n")
    probe = sim("preset:=paper_fst", f"config:={small}")
    for name, value in (("kp", PLAUSIBLE["track.clip.stiffness"].low), ("kb", PLAUSIBLE["track.bearing.stiffness"].low)):
        ok, reason = probe.set_parameter(name, value)
        assert ok, reason
    probe.spin_until(lambda: diagnostic(probe)[2]["state"] == "out_of_range", 30.0, "state out_of_range in /diagnostics")
    level, message, values = diagnostic(probe)
    assert level == DiagnosticStatus.ERROR and values["healthy"] == "false", message
    for words in ("out of range at t", "rail deflection", "kb [track.bearing.stiffness] = 100000 N/m (58x softer",
                  "kp [track.clip.stiffness] = 1e+06 N/m (100x softer", "change it back or call ~/reset"):
        assert words in message, message
    held = float(values["sim_time_s"])
    assert probe.set_parameter("kp", 1.0e8)[0] and probe.set_parameter("kb", 5.8e6)[0]
    probe.spin_until(lambda: diagnostic(probe)[2]["state"] == "running" and float(diagnostic(probe)[2]["sim_time_s"]) > held,
                     30.0, "the run to resume")
    probe.spin_until(lambda: diagnostic(probe)[0] != DiagnosticStatus.ERROR, 10.0, "the level to drop")
    assert np.isfinite(probe.array("rail/deflection")).all() and np.abs(probe.array("rail/deflection")).max() < 0.05


def test_every_refusal_is_logged_and_counted_and_keeps_the_type(sim, tmp_path):
    """Refusals rclpy makes before the node's callback (range, read-only, undeclared) reach the log and
    /diagnostics like the node's own; a refused value leaves `describe`'s type as it was; the log of a
    burst of changes names every parameter it changed."""
    from rcl_interfaces.srv import DescribeParameters

    probe = sim("preset:=paper_fst", "speed:=5.0")
    log = tmp_path / "sim_node.stderr"
    refusals = {("kp", -1.0): "kp = -1: must be a finite number >= 1e+06 and <= 1e+10 N/m",
                ("preset", "foo"): "preset = 'foo': preset is read-only",
                ("no_such_parameter", 1.0): "no_such_parameter: no such parameter of fst_sim",
                ("", 1.0): "'': an empty parameter name", ("a..b", 1.0): "'a..b': not a parameter name"}
    for (name, value), words in refusals.items():
        ok, reason = probe.set_parameter(name, value)
        assert not ok and reason.startswith(words), reason
        # /diagnostics (1 Hz) counts the refusals of the last 5 s and quotes the last one.
        probe.spin_until(lambda words=words: words in diagnostic(probe)[1]
                         and int(diagnostic(probe)[2]["refused_changes"]) >= 1, 10.0, f"{words!r} in /diagnostics")
    probe.spin_until(lambda: all(f"parameter change refused: {w}" in log.read_text() for w in refusals.values()), 10.0,
                     "the refusals in the log")
    from rcl_interfaces.srv import ListParameters

    listed = probe.call(ListParameters, "/fst_sim/list_parameters", ListParameters.Request()).result.names
    assert "" not in listed and "a..b" not in listed and "kp" in listed, "a refused name is not stored"

    def described_type(name: str) -> int:
        return probe.call(DescribeParameters, "/fst_sim/describe_parameters",
                          DescribeParameters.Request(names=[name])).descriptors[0].type

    for name, value, kind in (("kp", True, ParameterType.PARAMETER_DOUBLE), ("kp", "abc", ParameterType.PARAMETER_DOUBLE),
                              ("wheel_flats", 0, ParameterType.PARAMETER_BOOL)):
        assert not probe.set_parameter(name, value)[0]
        assert described_type(name) == kind, (name, value)

    # Three requests sent at once: however the worker coalesces them, the log names all three changes.
    client = probe.node.create_client(SetParameters, "/fst_sim/set_parameters")
    assert client.wait_for_service(timeout_sec=TIMEOUT)
    futures = [client.call_async(set_request({n: v})) for n, v in (("kp", 9e7), ("kb", 5e6), ("speed", 6.0))]
    probe.spin_until(lambda: all(f.done() for f in futures), 10.0, "the answers")
    assert all(f.result().results[0].successful for f in futures)

    def logged() -> str:
        return " ".join(line for line in log.read_text().splitlines() if "changed at t" in line)

    probe.spin_until(lambda: all(w in logged() for w in ("kp 1e+08 -> 9e+07", "kb 5.8e+06 -> 5e+06", "speed 5 -> 6")), 10.0,
                     "every change of the burst in the log")


def test_startup_refusals_help_and_signals(venv_bin, ros_env, tmp_path):
    """Every bad argument or file: exit 2 and one line on stderr, no traceback; --help exit 0; a signal at start-up honoured."""
    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)))
    (tmp_path / "broken.yaml").write_text("fst_sim: [1, 2\n")
    (tmp_path / "shape.yaml").write_text("fst_sim:\n  ros__parameters: 5\n")
    (tmp_path / "text_kp.yaml").write_text("fst_sim:\n  ros__parameters:\n    kp: stiff\n")
    (tmp_path / "huge.yaml").write_text("track:\n  n_slabs: 2000\n")
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "coarse.yaml").write_text("solver: {dt: 9.0e-5}\n")  # above line_fst's limit, 84.5 us
    missing = str(tmp_path / "missing.yaml")
    cases = {  # arguments -> words the one line must hold
        ("--ros-args", "-p", "kp:=1e400"): "kp = '1e400'",
        ("--ros-args", "-p", "kp"): "-p kp",
        ("--ros-args", "-p", f"config:={tmp_path / 'binary.yaml'}"): "not a text",
        ("--ros-args", "-p", f"config:={missing}"): "No such file",
        ("--ros-args", "-p", f"config:={tmp_path / 'huge.yaml'}"): "model too large",
        ("--ros-args", "--params-file", str(tmp_path / "broken.yaml")): "params file",
        ("--ros-args", "--params-file", str(tmp_path / "shape.yaml")): "params file",
        ("--ros-args", "--params-file", str(tmp_path / "text_kp.yaml")): "kp = 'stiff'",
        ("--ros-args", "-p", "dt:=0.001"): "above the RK4 stability limit",
        ("--ros-args", "-p", f"config:={tmp_path / 'coarse.yaml'}"): "start with -p dt:=",
        ("--ros-args", "-p", "kp:=nan"): "kp = nan: must be a finite number >= 1e+06 and <= 1e+10 N/m",
        ("--ros-args", "-p", "preset:=42"): "preset = 42 (int): must be text",
        ("--ros-args", "-p", "slab_mass:=1e-300"): "slab_mass = 1e-300: must be a finite number >= 100 and <= 200000 kg; plausible range (one slab",
        ("--unknown",): "unknown argument",
        # Nothing ignored: an undeclared name (with the closest declared one), an empty config, rclpy's range checks
        # in the node's words.
        ("--ros-args", "-p", "kpp:=1"): "-p kpp: no such parameter of fst_sim; did you mean kp?",
        ("--ros-args", "-p", "Kb:=1e6"): "-p Kb: no such parameter of fst_sim; did you mean kb?",
        ("--ros-args", "-p", f"config:={tmp_path / 'empty.yaml'}"): "must be a YAML mapping of config keys, got an empty file",
        ("--ros-args", "-p", "kp:=-1"): "kp = -1: must be a finite number >= 1e+06 and <= 1e+10 N/m",
        ("--ros-args", "-p", "kp:=0"): "kp = 0: must be a finite number >= 1e+06",
        ("--ros-args", "-p", "cars:=0"): "cars = 0: must be a finite number >= 1 and <= 100",
    }
    runs = {args: subprocess.Popen([str(venv_bin / "sim_node"), *args], env=ros_env, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True) for args in cases}
    helps = [subprocess.Popen([str(venv_bin / "sim_node"), flag], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for flag in ("-h",)]
    try:
        for args, words in cases.items():
            out, err = runs[args].communicate(timeout=300)  # 21 nodes start at once
            lines = [line for line in err.splitlines() if line.strip()]
            assert runs[args].returncode == 2, (args, out, err)
            assert len(lines) == 1 and words in lines[0] and lines[0].startswith("sim_node: error:"), (args, err)
        for run in helps:
            out, err = run.communicate(timeout=60)
            assert run.returncode == 0 and not err, err
            assert "usage: sim_node" in out and "kp" in out and "N/m" in out and ">= 1e+06 and <= 1e+10" in out
    finally:
        for run in (*runs.values(), *helps):
            end_process(run)
    # SIGTERM while importing and while starting (the model not ready yet): a clean exit 0, no traceback.
    for delay in (0.3, 1.5):
        proc = subprocess.Popen([str(venv_bin / "sim_node")], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            time.sleep(delay)  # a moment in the start-up, not a wait for DDS
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=10)
        finally:
            end_process(proc)  # a node that ignored the signal is not left running
        assert proc.returncode == 0 and "Traceback" not in out, out


def test_files_that_are_not_regular_end_the_node_with_exit_2(venv_bin, ros_env, tmp_path):
    """/dev/zero, a FIFO and a directory as config, a FIFO as params file: exit 2 and one line, from os.stat before the slow
    imports (0.4 s on a 2-core machine at load 20; before: /dev/zero read until the OOM killer, a FIFO blocked for ever)."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    cases = {("-p", "config:=/dev/zero"): "config file '/dev/zero': is a character device; must be a regular file",
             ("-p", f"config:={fifo}"): f"config file '{fifo}': is a FIFO (named pipe); must be a regular file",
             ("-p", f"config:={tmp_path}"): f"config file '{tmp_path}': is a directory; must be a regular file",
             ("--params-file", str(fifo)): f"params file '{fifo}': is a FIFO (named pipe); must be a regular file"}
    for args, words in cases.items():
        proc = subprocess.Popen([str(venv_bin / "sim_node"), "--ros-args", *args], env=ros_env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            out, err = proc.communicate(timeout=30)  # generous for a loaded machine; the hang it guards against is endless
        finally:
            end_process(proc)
        assert proc.returncode == 2 and err.strip() == f"sim_node: error: {words}", (args, err)


FUZZ_VALUES = (
    "nan", "inf", "-inf", "1e400", "25e6", "1e+08", "1.0e8", "  3e7 ", "abc", "", "0x10", "1_000",
    math.nan, math.inf, -math.inf, 0.0, 0, -1.0, -5, 1e300, 1e-300, 5e-324, 2**62,
    True, False, b"\x01\x02", [1.0, 2.0], [1, 2], [True], ["1e8"], None,
)


def test_parameter_fuzz_every_value_answered_node_alive(sim):
    """Every double parameter x values of every type, as `ros2 param set` sends them; then the sequences of issue 8."""
    from fst_ros.ros.params import DOUBLES, as_number

    probe = sim("cp:=0.0", wait=False)  # undamped clips: raising cp from 0 needs the exact analysis
    # Before the model is ready: answered (refused with "retry" while it starts), nothing breaks.
    for name, value in (("slab_mass", 1e-300), ("kp", 1e12), ("kp", 1e10), ("kp", 2e8)):
        ok, reason = probe.set_parameter(name, value)
        assert ok or reason, (name, value)
        if not ok and "must be a finite number" not in reason:  # out of range (slab_mass >= 100 kg, kp <= 1e10 N/m)
            assert "retry" in reason or "substeps" in reason, reason
    probe.wait_ready()
    defaults = {name: probe.get_parameter(name).double_value for name in DOUBLES}

    def clock_advances() -> None:
        t0 = probe.sim_time()
        probe.spin_until(lambda: probe.sim_time() > t0, 5.0, "/clock to advance")

    def set_until_judged(name: str, value) -> tuple[bool, str]:
        end = time.monotonic() + 180.0  # the niced helper works through the queued analyses behind any other load
        while True:
            ok, reason = probe.set_parameter(name, value)
            if ok or "retry" not in reason or time.monotonic() > end:
                return ok, reason
            probe.spin_for(0.2)

    outcomes = {}
    for name in DOUBLES:
        for value in FUZZ_VALUES:
            ok, reason = probe.set_parameter(name, value)
            outcomes[name, repr(value)] = ok
            if ok:
                undo_ok, undo_reason = set_until_judged(name, defaults[name])
                assert undo_ok, f"undoing {name} = {value!r}: {undo_reason}"
            else:
                assert reason, f"{name} = {value!r} refused without a reason"
                if isinstance(value, str):
                    number = as_number(name, value)  # text that reads as a number is refused as that number
                    assert repr(value) in reason or (number is not None and (f"{number:g}" in reason or repr(number) in reason)), reason
                elif isinstance(value, float) and math.isfinite(value):
                    assert repr(value) in reason or f"{value:g}" in reason, f"the reason names the value: {reason}"
        clock_advances()
        assert probe.get_parameter(name).double_value == defaults[name], name
    for name in ("kp", "kb", "speed", "real_time_factor"):  # text that reads as a finite number is that number
        for text in ("25e6", "1e+08", "1.0e8", "  3e7 "):
            assert outcomes[name, repr(text)] == (name in ("kp", "kb")), (name, text)
    for name in DOUBLES:
        for value in ("nan", "inf", "1e400", "abc", math.nan, math.inf, True, [1.0, 2.0], None, b"\x01\x02"):
            assert not outcomes[name, repr(value)], (name, value)

    # Damping 0 -> > 0: judged once its exact analysis is in (refused with "retry" until then), then applied.
    ok, reason = probe.set_parameter("cp", 3.0e4)
    assert ok or "retry" in reason, reason
    ok, reason = set_until_judged("cp", 3.0e4)
    assert ok, reason
    assert probe.get_parameter("cp").double_value == 3.0e4
    # Undo an accepted change after the exact limit of the changed model came in (issue 8 item 8).
    assert probe.set_parameter("kp", 1.0e6)[0]
    probe.spin_until(lambda: diagnostic(probe)[2]["dt_limit_exact"] == "true"
                     and probe.get_parameter("kp").double_value == 1.0e6, 180.0,  # the niced helper queues behind the fuzz's analyses
                     "the exact limit of kp = 1e6")
    ok, reason = probe.set_parameter("kp", 1.0e8)
    assert ok, reason
    # Other calls: undeclared and read-only parameters, a batch with one bad value (atomic: nothing applied).
    assert not probe.set_parameter("no_such_parameter", 1.0)[0]
    assert not probe.set_parameter("dt", 1e-5)[0]
    batch = probe.call(SetParametersAtomically, "/fst_sim/set_parameters_atomically", SetParametersAtomically.Request(
        parameters=set_request({"kb": 6e6, "cb": "nan"}).parameters)).result
    assert not batch.successful and "cb" in batch.reason and probe.get_parameter("kb").double_value == defaults["kb"]
    clock_advances()

    # The stability helper process killed: restarted, and the diagnostics say so.
    pid = int(diagnostic(probe)[2]["helper_pid"])
    os.kill(pid, signal.SIGKILL)
    probe.spin_until(lambda: "restarted" in diagnostic(probe)[1] and int(diagnostic(probe)[2]["helper_restarts"]) >= 1, 10.0,
                     "the helper restart in the diagnostics")
    assert diagnostic(probe)[0] == DiagnosticStatus.WARN
    assert int(diagnostic(probe)[2]["helper_pid"]) != pid
    clock_advances()


def test_storm_of_changes_keeps_the_stream_rate_and_the_last_value(sim):
    """Bursts of kp changes from one client: all answered in order, 50 Hz and real time held, the last value in force."""
    from rclpy.executors import SingleThreadedExecutor

    # A slow train stays on the rail for the whole test; half real time leaves the node room on a loaded 2-core
    # machine, so what the storm takes from the stepping shows instead of the machine's own limit.
    probe = sim("preset:=paper_fst", "speed:=5.0", "real_time_factor:=0.5")
    probe.spin_for(1.0)
    before = probe.array("rail/deflection").max()
    # A light client of its own (the probe takes every 1000-value profile): the storm and /clock only.
    storm = rclpy.create_node("fst_storm")
    executor = SingleThreadedExecutor()
    executor.add_node(storm)
    clock: list[tuple[float, float]] = []
    # 1000 deep: while this process sends its bursts it takes nothing, and a keep-last 10 queue would drop ticks the
    # node did publish (counted as a lower stream rate).
    storm.create_subscription(Clock, "/clock", lambda m: clock.append((time.monotonic(), m.clock.sec + 1e-9 * m.clock.nanosec)), 1000)
    client = storm.create_client(SetParameters, "/fst_sim/set_parameters")
    assert client.wait_for_service(timeout_sec=TIMEOUT)

    def spin(seconds: float, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            executor.spin_once(timeout_sec=0.005)

    spin(1.0)
    # The baseline on this machine as it is now (a loaded machine may not hold real time even without a storm).
    n_base = len(clock)
    spin(2.0)
    (bw0, bs0), (bw1, bs1) = clock[n_base], clock[-1]
    base_rate, base_factor = (len(clock) - 1 - n_base) / (bw1 - bw0), (bs1 - bs0) / (bw1 - bw0)
    answered: list[int] = []
    futures = []
    values = [2.5e7 if i % 2 == 0 else 1.0e8 for i in range(300)]
    values[-1] = 2.5e7
    n0 = len(clock)
    try:
        for i, value in enumerate(values):  # bursts of 10 requests every 0.1 s, for 3 s
            future = client.call_async(set_request({"kp": value}))
            future.add_done_callback(lambda _f, i=i: answered.append(i))
            futures.append(future)
            if i % 10 == 9:
                spin(0.1)
        spin(20.0, lambda: len(answered) == len(values))
        spin(0.5)
    finally:
        executor.shutdown()
        storm.destroy_node()
    assert answered == list(range(len(values))), "every request answered, in order"
    assert all(f.result().results[0].successful for f in futures), [f.result().results[0].reason for f in futures][:3]
    (wall0, sim0), (wall1, sim1) = clock[n0], clock[-1]
    rate, factor = (len(clock) - 1 - n0) / (wall1 - wall0), (sim1 - sim0) / (wall1 - wall0)
    # The storm costs neither rate nor pace: within 10 % of the requested 50 Hz and 0.5, or of what the machine gave
    # just before it (the lower of the two).
    assert rate >= 0.9 * min(50.0, base_rate) and rate <= 1.1 * 50.0, f"stream rate {rate:.1f} Hz during the storm, {base_rate:.1f} before"
    assert factor >= 0.9 * min(0.5, base_factor) and factor <= 1.1 * 0.5, (
        f"real-time factor {factor:.3f} during the storm, {base_factor:.3f} before")
    assert probe.get_parameter("kp").double_value == 2.5e7
    probe.spin_for(1.0)
    assert probe.array("rail/deflection").max() > 1.05 * before, "the last value (softer clips) is the one in force"


def test_params_file_reset_and_pause(sim, tmp_path):
    params = tmp_path / "fst_sim.yaml"
    params.write_text("fst_sim:\n  ros__parameters:\n    preset: paper_fst\n    headway: 0.2\n    kb: 8000000\n    speed: 60.0\n")
    probe = sim(params_file=params)
    assert probe.get_parameter("kb").double_value == 8e6, "an integer in the file becomes the double it means"
    assert probe.get_parameter("headway").double_value == 0.2
    rear = lambda: probe.array("vehicle/state")[0]  # noqa: E731  (row of the rear wheel: x first)
    probe.spin_until(lambda: rear() > 5.0, 10.0, "the train to move")

    answer = probe.call(Trigger, "/fst_sim/reset", Trigger.Request())
    assert answer.success
    t_reset = probe.sim_time()
    probe.spin_until(lambda: rear() < 1.0, 2.0, "the train back at its start")
    assert probe.sim_time() >= t_reset, "the clock never goes back"

    answer = probe.call(SetBool, "/fst_sim/pause", SetBool.Request(data=True))
    assert answer.success
    probe.spin_for(0.3)  # messages already in flight
    paused_at, count = probe.sim_time(), probe.count("clock")
    probe.spin_until(lambda: diagnostic(probe)[2]["state"] == "paused", 3.0, "state paused")
    probe.spin_for(1.0)
    assert probe.count("clock") == count and probe.sim_time() == paused_at

    answer = probe.call(SetBool, "/fst_sim/pause", SetBool.Request(data=False))
    assert answer.success
    probe.spin_until(lambda: probe.sim_time() > paused_at + 0.5, 5.0, "the clock to advance again")

    # Continuous operation: the train leaves (rear axle past 104 m), 0.2 s later the next one enters at x = 0.
    probe.spin_until(lambda: rear() > 104.0, 10.0, "the train to leave the model")
    probe.spin_until(lambda: rear() < 0.0, 5.0, "the next train")
    front = probe.array("vehicle/state").reshape(4, 7)[3, 0]
    assert 0.0 <= front < 2.0, f"front axle entering at x = 0 (60 m/s, 20 ms per message), got {front}"
    probe.spin_until(lambda: int(diagnostic(probe)[2]["passages"]) >= 1, 3.0, "the passage count")
