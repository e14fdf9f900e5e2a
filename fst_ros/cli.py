"""``fst-sim``: offline runs of the model (docs/MODEL.md, Offline runs)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .model.config import PRESETS, ConfigError, load_config
from .model.solver import StabilityError


def _finite(value):
    """``value`` with every non-finite float as None: summary.json is strict JSON (RFC 8259 has no NaN or Infinity,
    which jq and JavaScript refuse), null where a peak does not exist (no wheel on the section before a stop)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _run(args: argparse.Namespace) -> int:
    from .model import simulate

    config = load_config(args.config, args.preset, args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # disable=None: tqdm switches itself off when stderr is not a terminal.
    with tqdm(unit="out", desc="simulating", file=sys.stderr, leave=False, disable=True if args.quiet else None) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        result = simulate.run(config, progress=progress)
    channels = simulate.channels(result)
    summary = simulate.summary(result, channels)
    if args.snapshots:
        channels.update(simulate.snapshots(result, args.snapshots))
    np.savez_compressed(out / "timeseries.npz", **channels)
    summary = _finite(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    shown = {k: v for k, v in summary.items() if k != "config"}
    print(json.dumps(shown, indent=2, allow_nan=False))
    if result.status == "out_of_range":  # stopped where the state left the plausible envelope (docs/MODEL.md)
        print(f"fst-sim: {result.message}", file=sys.stderr)
        return 1
    if result.status != "running":
        print(f"fst-sim: run failed: {result.message}", file=sys.stderr)
        return 1
    if summary.get("contact_peak_stable") is False:
        print(f"fst-sim: warning: dt = {summary['dt']:.4g} s is above the RK4 limit {summary['contact_peak_dt_limit']:.4g} s "
              "at the peak contact force (Hertz contact stiffens with the load); set a smaller solver.dt or "
              "solver.safety_fraction", file=sys.stderr)
    if summary["contact_chatter"]:
        print("fst-sim: warning: contact chatter detected (dt above the RK4 stability limit?)", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fst-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one simulation and write summary.json and timeseries.npz")
    run.add_argument("--config", help="YAML config file (SI units)")
    run.add_argument("--preset", choices=PRESETS, help="start from a shipped preset")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a dotted config key, e.g. track.clip.stiffness=25e6 (repeatable)")
    run.add_argument("--out", required=True, help="output directory")
    run.add_argument("--snapshots", type=float, nargs="*", metavar="T",
                     help="also store rail/slab deflection and clip force profiles at these times (s)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)
    show = sub.add_parser("config", help="print the resolved config as YAML")
    show.add_argument("--config")
    show.add_argument("--preset", choices=PRESETS)
    show.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    show.set_defaults(func=_show)
    return parser


def _show(args: argparse.Namespace) -> int:
    import yaml

    print(yaml.safe_dump(load_config(args.config, args.preset, args.set).to_dict(), sort_keys=False), end="")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, StabilityError, ValueError) as err:
        print(f"fst-sim: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fst-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
