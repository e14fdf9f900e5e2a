"""Benchmark: recorder_node at a high publish rate, and fst-replay speed.

    .venv/bin/python benchmarks/record.py [--rates 50,200] [--seconds 10] [--domain 85] [--no-rrd] [--no-replay]
                                          [--sim-param NAME:=VALUE ...] [--soak-minutes N] [--keep]

For each rate, one after the other in one run: starts sim_node (all topics at that rate) and
recorder_node as separate processes, plus a reference subscriber here, records ``--seconds`` of wall
time, stops the recorder with SIGINT and reports, from the bag read back with rosbags:

- loss: simulator ticks (the reference subscriber's /clock values inside the bag's time span) with
  no message in the bag, per topic; "zero loss" means every published message is in the bag;
- messages per second written, the recorder's CPU share (user + system time over wall time, of one
  core), and the bag size per simulated minute;
- replay speed: simulated seconds converted to .rrd per wall second by ``fst_ros.record.replay.replay``;
- whether the .mcap's log times are non-decreasing in file order (the mcap package's reader);
- memory: the resident set size (RSS) of the recorder and of sim_node, sampled every 10 s over the
  recorded interval, and each one's least-squares slope in MiB per minute (``--soak-minutes N``
  records N minutes, for the slope over hours of recording: a flat recorder is < 0.1 MiB/min).

Environment: loopback discovery only, its own ROS_DOMAIN_ID, logs in a temporary folder; the bag and .rrd are
removed at the end (an hour at 50 Hz is 7 GB), ``--keep`` keeps them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

BIN = Path(sys.executable).parent
NS = "/fst_sim"
PROFILES = ("rail/deflection", "slab/deflection", "clip/force", "bearing/force", "wheel/contact_force", "vehicle/state")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


RSS_PERIOD = 10.0  # s between RSS samples
WARM_UP = 120.0  # s of recording left out of the second slope


def rss_mib(pid: int) -> float:
    """Resident set size of process ``pid`` (MiB), from /proc/PID/status."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def slope_per_minute(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of (seconds, MiB) samples, in MiB per minute (nan with fewer than 3 samples)."""
    if len(samples) < 3:
        return float("nan")
    n = len(samples)
    mean_t = sum(t for t, _ in samples) / n
    mean_m = sum(m for _, m in samples) / n
    var = sum((t - mean_t) ** 2 for t, _ in samples)
    return 60.0 * sum((t - mean_t) * (m - mean_m) for t, m in samples) / var if var > 0 else float("nan")


def wait(condition, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out waiting for {what}")
        time.sleep(0.05)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rates", default="50,200", help="publish rates (Hz), comma separated")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--domain", default="85")
    parser.add_argument("--no-rrd", action="store_true")
    parser.add_argument("--keep", action="store_true", help="keep the recorded bag and .rrd (their folder is printed)")
    parser.add_argument("--no-replay", action="store_true",
                        help="skip the replay of the bag (a soak's bag takes longer to replay than it took to record)")
    parser.add_argument("--soak-minutes", type=float, default=None,
                        help="record this many minutes (instead of --seconds) and report the RSS slopes of both processes")
    parser.add_argument(
        "--sim-param", action="append", default=[], metavar="NAME:=VALUE",
        help="extra sim_node parameter, repeatable (e.g. visualization:=false to measure without the 3D view topics)",
    )
    args = parser.parse_args()
    if args.soak_minutes is not None:
        args.seconds = 60.0 * args.soak_minutes
    reports = [measure(float(rate), args) for rate in args.rates.split(",")]
    print(json.dumps(reports, indent=2))
    return 0 if all(r["zero_loss"] and r["log_times_non_decreasing"] for r in reports) else 1


def measure(rate: float, args: argparse.Namespace) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="fst_record_bench_"))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=args.domain, ROS_LOG_DIR=str(tmp / "ros_log"))
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_LOG_DIR")})

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = rclpy.create_node("record_bench_listener")
    clocks: list[int] = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()

    bag, rrd = tmp / "bench", tmp / "bench.rrd"
    procs: list[subprocess.Popen] = []
    try:
        params = [a for p in [f"publish_rate:={rate}", *args.sim_param] for a in ("-p", p)]
        sim = subprocess.Popen([BIN / "sim_node", "--ros-args", *params], env=env,
                               stdout=open(tmp / "sim.log", "wb"), stderr=subprocess.STDOUT)
        procs.append(sim)
        wait(lambda: len(clocks) > 0, "sim_node's first /clock", timeout=600.0)  # a loaded machine: the start-up limit first
        rec_args = [BIN / "recorder_node", "-o", bag] + (["--no-rrd"] if args.no_rrd else ["--rrd", rrd])
        rec = subprocess.Popen(rec_args, env=env, stdout=open(tmp / "rec.log", "wb"), stderr=subprocess.STDOUT)
        procs.append(rec)
        wait(lambda: all(node.count_subscribers(f"{NS}/{t}") >= 1 for t in PROFILES) and node.count_subscribers("/clock") >= 2,
             "recorder subscriptions", timeout=600.0)
        cpu0, wall0, n0, epoch0 = cpu_seconds(rec.pid), time.monotonic(), len(clocks), time.time_ns()
        rss: dict[str, list[tuple[float, float]]] = {"recorder": [], "sim_node": []}
        end = wall0 + args.seconds
        while True:  # the measured interval itself (a benchmark, not a test), with the RSS samples
            for name, proc in (("recorder", rec), ("sim_node", sim)):
                rss[name].append((time.monotonic() - wall0, rss_mib(proc.pid)))
            if time.monotonic() >= end:
                break
            time.sleep(min(RSS_PERIOD, max(0.0, end - time.monotonic())))
        cpu1, wall1, n1, epoch1 = cpu_seconds(rec.pid), time.monotonic(), len(clocks), time.time_ns()
        print_rss(rss, rate, wall1 - wall0, args.no_rrd)  # at once: reading the bag back and replaying it take a while
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=60)
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    from rosbags.highlevel import AnyReader

    times: dict[str, list[int]] = {}
    with AnyReader([bag]) as reader:
        for conn, timestamp, _ in reader.messages():
            times.setdefault(conn.topic, []).append(timestamp)
    bag_clocks = set(times.get("/clock", []))
    lo, hi = min(bag_clocks), max(bag_clocks)
    # Ticks the reference subscriber saw inside the bag's span (a topic's first match may lag by a few
    # ticks). The stop (SIGINT) lands at an arbitrary moment, so the bag's last tick may hold only part
    # of its set (topics arrive on separate readers): the profiles are counted up to the tick before it.
    loss = {}
    for topic in ["/clock"] + [f"{NS}/{t}" for t in PROFILES]:
        have = set(times.get(topic, []))
        start = min(have) if have else hi
        reference = [c for c in clocks if max(lo, start) <= c <= hi and (topic == "/clock" or c < hi)]
        loss[topic] = sum(c not in have for c in reference)
    sim_span = (hi - lo) * 1e-9
    wall = wall1 - wall0
    total_messages = sum(len(v) for v in times.values())
    size = sum(f.stat().st_size for f in bag.iterdir())
    from mcap.reader import make_reader

    in_window, ordered, last_log = 0, True, -1
    with open(bag / f"{bag.name}_0.mcap", "rb") as stream:  # publish time = the recorder's receive time
        for _, _, m in make_reader(stream).iter_messages(log_time_order=False):  # one at a time: a soak's bag is GBs
            in_window += epoch0 <= m.publish_time <= epoch1
            ordered = ordered and m.log_time >= last_log
            last_log = m.log_time

    replay_wall = replay_speed = float("nan")
    if not args.no_replay:
        from fst_ros.record.replay import replay

        tic = time.perf_counter()
        result = replay(bag, tmp / "replayed.rrd")
        replay_wall = time.perf_counter() - tic
        replay_speed = result.sim_seconds / replay_wall

    report = {
        "publish_rate_hz": rate,
        "sim_params": args.sim_param,
        "achieved_tick_rate_hz": (n1 - n0) / wall,
        "recorded_sim_seconds": sim_span,
        "messages_in_bag": total_messages,
        "messages_per_second": in_window / wall,
        "lost_messages_per_topic": loss,
        "zero_loss": all(v == 0 for v in loss.values()),
        "recorder_cpu_share_of_one_core": (cpu1 - cpu0) / wall,
        "rrd": not args.no_rrd,
        "bag_bytes": size,
        "bag_mb_per_simulated_minute": size / sim_span * 60 / 1e6 if sim_span else 0.0,
        "replay_wall_s": replay_wall,
        "replay_speed_sim_s_per_wall_s": replay_speed,
        "log_times_non_decreasing": ordered,
        "rss_mib_first_last": {name: (samples[0][1], samples[-1][1]) for name, samples in rss.items()},
        "rss_slope_mib_per_min": {name: slope_per_minute(samples) for name, samples in rss.items()},
        # The same without the first WARM_UP s (the recorder's views and type supports load as topics come).
        "rss_slope_after_warm_up_mib_per_min": {name: slope_per_minute([(t, m) for t, m in samples if t >= WARM_UP])
                                                for name, samples in rss.items()},
        "rss_samples_s_mib": rss,
    }
    print(json.dumps(report), file=sys.stderr, flush=True)
    print_rss(rss, rate, wall, args.no_rrd)
    if args.keep:
        print(f"kept: {tmp}", file=sys.stderr)
    else:  # an hour's soak leaves 7 GB of bag and .rrd
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def print_rss(rss: dict[str, list[tuple[float, float]]], rate: float, wall: float, no_rrd: bool) -> None:
    """One line: each process's RSS slope over the whole interval and after WARM_UP, and its first and last sample."""
    slopes = {name: slope_per_minute(samples) for name, samples in rss.items()}
    warm = {name: slope_per_minute([(t, m) for t, m in samples if t >= WARM_UP]) for name, samples in rss.items()}
    ends = {name: (samples[0][1], samples[-1][1]) for name, samples in rss.items()}
    print(f"RSS over {wall / 60:.1f} min at {rate:g} Hz ({'without' if no_rrd else 'with'} the .rrd): recorder "
          f"{slopes['recorder']:+.3f} MiB/min ({ends['recorder'][0]:.1f} -> {ends['recorder'][1]:.1f} MiB), sim_node "
          f"{slopes['sim_node']:+.3f} MiB/min ({ends['sim_node'][0]:.1f} -> {ends['sim_node'][1]:.1f} MiB); after the first "
          f"{WARM_UP:g} s: recorder {warm['recorder']:+.3f}, sim_node {warm['sim_node']:+.3f} MiB/min", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
