"""The ``trackride tune`` subcommand: suspension tuning from the command line.

    trackride tune [--vehicle FILE] [--speeds 1:18:1] [--sigma2 0.01[,...]] [--alpha 1.5[,...]] [--terrain FILE ...]
                   [--measure hull|iso|absorbed_power|OUTPUT] [--parametrisation independent|shared|grouped]
                   [--groups "1,2;3,4,5;6,7"] [--steps 500] [--optimizer lbfgs|adam]
                   [--travel-limit M] [--load-fraction F] [--out DIR] [--resume]
                   [--damper curve|linear] [--max-stop-contact P] [--parameters k_s,c_bump,c_rebound]

Wire it into a parser with :func:`add_parser` (``add_parser(subparsers)``). It tunes, prints
baseline vs tuned cost and metrics, and writes into ``--out`` (default ``tuning``), as one set (all
renamed into place once all are written: a failure in the middle leaves the previous set):
``tuned_vehicle.toml`` (readable by :func:`trackride_jax.io.load_vehicle`), ``history.csv``,
``metrics.csv``, ``summary.txt``, ``cost_history.png``, ``rms_vs_speed.png``,
``wheel_parameters.png`` and the checkpoint ``checkpoint.json`` + ``checkpoint_vehicle.toml`` (the
best design so far; written every ``--checkpoint-every`` steps, at the end, and on Ctrl-C).
``--resume`` continues from the checkpoint in ``--out`` (same settings required); ``--steps`` counts
all steps, those before the checkpoint included.

A ``--vehicle`` file with a ``[suspension]`` table (a damper curve, stops) tunes its damper curve
(``--damper curve``, the default for such a file): ``k_s`` and the bump and rebound slopes per
wheel, every response of the statistical linearisation at each terrain and speed, with the
stop-contact limit ``--max-stop-contact`` (default 0.05 where the suspension has a stop); the
tuned vehicle file carries the tuned ``[suspension]`` table (``c_s`` = the curve's mean
low-speed slope). ``--damper linear`` tunes the file's linear ``c_s`` instead.

Exit status: 0 done, 130 interrupted (Ctrl-C; the best result so far is written).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .._errors import InvalidParameterError
from ._common import CommandParser, parse_speeds, provenance, static_words, uninterrupted, vehicle_from_args

CHECKPOINT_FORMAT = "trackride-tuning-checkpoint"
CHECKPOINT_VERSION = 1
FILES = ("tuned_vehicle.toml", "history.csv", "metrics.csv", "summary.txt", "cost_history.png",
         "rms_vs_speed.png", "wheel_parameters.png", "checkpoint.json", "checkpoint_vehicle.toml")
EXIT_INTERRUPTED = 130
EXIT_INFEASIBLE = 3  # the tuned design violates a constraint


# -- parser -------------------------------------------------------------------------------------

def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tune`` (shared by :func:`add_parser` and the standalone :func:`main`)."""
    p.add_argument("--vehicle", help="baseline vehicle TOML file (default: the paper's vehicle)")
    p.add_argument("--k-s", type=float, help="baseline suspension stiffness for all wheels [N/m] (the start)")
    p.add_argument("--c-s", type=float, help="baseline suspension damping for all wheels [N s/m] (the start)")
    p.add_argument("--speeds", default="1:18:1", help="mission speeds 'start:stop:step' or 'v1,v2,...' [m/s] "
                   "(default 1:18:1)")
    p.add_argument("--speed-weights", help="share of time at each speed, comma list (default uniform)")
    p.add_argument("--sigma2", default="0.01", help="terrain variance [m^2]; a comma list gives several terrains "
                   "(default 0.01)")
    p.add_argument("--alpha", default="1.5", help="terrain coefficient [rad/m]; one value or one per terrain "
                   "(default 1.5)")
    p.add_argument("--terrain", action="append", metavar="FILE",
                   help="terrain TOML file (first_order, iso8608 or exponential); repeat for several terrains "
                        "(replaces --sigma2/--alpha)")
    p.add_argument("--terrain-weights", help="share of time on each terrain, comma list (default uniform)")
    p.add_argument("--measure", default="hull", metavar="{hull,iso,absorbed_power,OUTPUT}",
                   help="comfort measure: hull (default), iso (ISO 2631-1 at --station), absorbed_power, or a "
                        "registry output name")
    p.add_argument("--station", default="0.0", help="station of the iso/absorbed_power measures: x [m from the "
                   "C.G., rearwards +] or cg, leading_wheel, trailing_wheel (default 0.0)")
    p.add_argument("--pitch-length", type=float, help="r [m] of the hull measure (default sqrt(I_h/m_h))")
    p.add_argument("--iso-pitch-factor", type=float, help="add We pitch to the iso measure with this factor [m/rad]")
    p.add_argument("--parametrisation", default="independent", metavar="{independent,shared,grouped}",
                   help="independent (default), shared or grouped")
    p.add_argument("--groups", help="wheel groups for grouped, e.g. '1,2;3,4,5;6,7' (wheel 1 = leading wheel; a "
                                    "two-track vehicle: stations with --sides symmetric, its wheels L1, R1, L2, ... "
                                    "numbered 1, 2, 3, ... with --sides per_side)")
    p.add_argument("--sides", choices=("symmetric", "per_side"),
                   help="a two-track vehicle: symmetric (default: one k_s, c_s per station, on both sides) or "
                        "per_side (one per wheel and side)")
    p.add_argument("--undamped", help="wheels without a damper, comma list, wheel 1 = leading "
                                      "(default: those with c_s = 0)")
    p.add_argument("--k-bounds", help="'lower,upper' suspension stiffness [N/m] (default 5e4,5e5)")
    p.add_argument("--c-bounds", help="'lower,upper' suspension damping [N s/m] (default 2e3,1e5)")
    p.add_argument("--travel-limit", type=float, help="suspension travel [m]: 3-sigma deflection <= limit")
    p.add_argument("--travel-exceedance", type=float, metavar="P",
                   help="instead of 3 sigma: the largest probability that a wheel is at a stop at a given instant "
                        "(applies to --travel-limit and --total-travel)")
    p.add_argument("--load-fraction", type=float, help="rms dynamic wheel load <= fraction * static load")
    p.add_argument("--min-hull-frequency", type=float, default=0.5,
                   help="lowest hull-mode natural frequency >= this [Hz] (default 0.5: out of the motion-sickness "
                        "band 0.1-0.5 Hz of ISO 2631-1 Annex D; 0 = no limit)")
    p.add_argument("--min-wheel-damping", type=float,
                   help="lowest wheel-mode damping ratio >= this (0-1; default: no limit)")
    p.add_argument("--total-travel", type=float,
                   help="wheel travel rebound stop to bump stop [m]: 3-sigma travel measured from the static position "
                        "on both sides (soft springs sag into the bump travel)")
    p.add_argument("--preload", type=float,
                   help="torsion-bar preload per wheel [N]: the spring force with the wheel on its rebound stop "
                        "(replaces the vehicle file's preload; default: the file's, else 0)")
    p.add_argument("--max-hull-sag", type=float, help="largest static drop of the C.G. [m]")
    p.add_argument("--max-pitch-trim", type=float, help="largest static |pitch trim| [rad]")
    p.add_argument("--damper", choices=("curve", "linear"),
                   help="curve: tune the damper curve of the --vehicle file's [suspension] table by statistical "
                        "linearisation (the default for a file with one); linear: tune its linear c_s (the table "
                        "unused)")
    p.add_argument("--max-stop-contact", type=float, metavar="P",
                   help="with --damper curve: the largest probability that a wheel is on a stop (default 0.05 for a "
                        "suspension with a stop; 0 = no limit)")
    p.add_argument("--parameters", metavar="LIST",
                   help="the tuned fields, comma list (default k_s,c_s; with --damper curve k_s,c_bump,c_rebound; "
                        "also c_bump_blowoff, c_rebound_blowoff, v_knee_bump, v_knee_rebound where the curve has "
                        "knees)")
    p.add_argument("--knee-bounds", help="'lower,upper' knee velocity [m/s] of a tuned v_knee_bump / v_knee_rebound "
                                         "(default 0.02,5)")
    p.add_argument("--solver", default="auto", choices=("auto", "modal", "bartels-stewart", "kronecker"),
                   help="auto (default: per design the modal closed form where it is exact, else block elimination), modal, bartels-stewart or kronecker")
    p.add_argument("--steps", type=int, default=500, help="most optimiser steps (default 500; lbfgs stops earlier when stationary)")
    p.add_argument("--optimizer", default="lbfgs", metavar="{lbfgs,adam}",
                   help="lbfgs (default: stops when stationary) or adam")
    p.add_argument("--learning-rate", type=float, default=0.1, help="Adam step size (default 0.1)")
    p.add_argument("--out", default="tuning", help="output directory (default: tuning)")
    p.add_argument("--pareto", choices=("travel", "load"),
                   help="instead of one tuning: the trade-off curve of optimal comfort against the travel limit or "
                        "the wheel-load fraction (pareto_<kind>.csv and .png in --out)")
    p.add_argument("--pareto-limits", default=None,
                   help="'low,high,count' of the limits (default travel 0.2,0.45,12 m; load 0.3,1.0,12)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    p.add_argument("--overwrite", action="store_true",
                   help="start afresh in an --out that holds a checkpoint (replacing it)")
    p.add_argument("--checkpoint-every", type=int, default=50, help="write the checkpoint every N steps (default 50)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_parser(subparsers):
    """Register the ``tune`` subcommand on an ``argparse`` subparsers object; returns its parser."""
    p = subparsers.add_parser("tune", help="tune per-wheel suspension stiffness and damping (optax)",
                              description="Tune per-wheel suspension stiffness k_s and damping c_s (optax) over a "
                                          "mission profile, subject to travel and wheel-load limits.")
    add_arguments(p)
    p.set_defaults(func=cmd_tune, out_kind="dir")
    return p


def build_parser() -> argparse.ArgumentParser:
    """A standalone parser for ``tune`` (used by ``studies/tune_paper_vehicle.py``)."""
    p = CommandParser(prog="trackride tune", description="Tune per-wheel suspension stiffness k_s and "
                                "damping c_s (optax) over a mission profile, subject to travel and wheel-load limits.")
    add_arguments(p)
    p.set_defaults(func=cmd_tune, out_kind="dir")
    return p


def main(argv=None) -> int:
    """Run ``tune`` with its own parser; errors in the input give exit status 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"trackride tune: error: {exc}", file=sys.stderr)
        return 2


# -- argument conversion --------------------------------------------------------------------------

def _floats(name, text):
    if text is None:
        return None
    try:
        return [float(x) for x in str(text).split(",") if x.strip() != ""]
    except ValueError:
        raise InvalidParameterError(f"{name} must be a comma list of numbers, got {text!r}") from None


def _wheels(name, text):
    """0-based wheel indices from the CLI's 1-based wheel numbers (wheel 1 = leading wheel)."""
    numbers = _ints(name, text)
    if any(i < 1 for i in numbers):
        raise InvalidParameterError(f"{name} lists wheel numbers from 1 (the leading wheel), got {text!r}")
    return [i - 1 for i in numbers]


def _ints(name, text):
    try:
        return [int(x) for x in str(text).split(",") if x.strip() != ""]
    except ValueError:
        raise InvalidParameterError(f"{name} must be a comma list of wheel indices, got {text!r}") from None


def _pair(name, text):
    if text is None:
        return None
    vals = _floats(name, text)
    if len(vals) != 2:
        raise InvalidParameterError(f"{name} must be 'lower,upper', got {text!r}")
    return tuple(vals)


def _station(text):
    try:
        return float(text)
    except ValueError:
        return text


def _first_order_terrains(args):
    """The first-order terrains of --sigma2 / --alpha (comma lists)."""
    from ..model._terrain import Terrain

    sigma2s = _floats("--sigma2", args.sigma2)
    alphas = _floats("--alpha", args.alpha)
    if not sigma2s or not alphas or (len(alphas) != 1 and len(alphas) != len(sigma2s)):
        raise InvalidParameterError(f"--alpha must give one value or one per --sigma2 value, got "
                                    f"--sigma2 {args.sigma2!r} --alpha {args.alpha!r}")
    if len(alphas) == 1:
        alphas = alphas * len(sigma2s)
    return [Terrain(s, a) for s, a in zip(sigma2s, alphas)]


DEFAULT_MAX_STOP_CONTACT = 0.05
"""The stop-contact limit of ``--damper curve`` for a suspension with a stop, unless
``--max-stop-contact`` is given."""


def suspension_from_args(args):
    """The nonlinear suspension of ``--damper curve`` (the ``--vehicle`` file's ``[suspension]``
    table), or None for a linear damper: ``--damper`` defaults to ``curve`` for a file with the
    table, ``linear`` otherwise."""
    import tomllib

    from .. import io as tio

    damper = getattr(args, "damper", None)
    has_table = False
    if args.vehicle:
        try:
            has_table = "suspension" in tomllib.loads(Path(args.vehicle).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            has_table = False  # load_vehicle reports the file
    if damper == "curve" and not has_table:
        raise InvalidParameterError("--damper curve needs a --vehicle file with a [suspension] table "
                                    f"([suspension.damper] with c_bump, c_rebound), got "
                                    f"{'no --vehicle' if not args.vehicle else repr(str(args.vehicle))}")
    if damper == "linear" or not has_table:
        if getattr(args, "max_stop_contact", None):
            raise InvalidParameterError("--max-stop-contact needs --damper curve (a --vehicle file with a "
                                        "[suspension] table that has a stop)")
        return None
    if args.c_s is not None:
        raise InvalidParameterError(f"--c-s {args.c_s:g} sets a linear damper, but --damper curve tunes the file's "
                                    "[suspension.damper] curve (give --damper linear to tune c_s)")
    return tio.load_suspension(args.vehicle)


def _parameters(args):
    text = getattr(args, "parameters", None)
    if text is None:
        return None
    names = [x.strip() for x in str(text).split(",") if x.strip()]
    if not names:
        raise InvalidParameterError(f"--parameters must be a comma list of field names, got {text!r}")
    return tuple(names)


def problem_from_args(args):
    """A :class:`~trackride_jax.TuningProblem` from parsed arguments (validated)."""
    from .. import io as tio
    from ..analysis.tuning import (
        CONSTRAINT_TYPES,
        DEFAULT_C_BOUNDS,
        DEFAULT_K_BOUNDS,
        DEFAULT_KNEE_BOUNDS,
        MissionProfile,
        TuningProblem,
    )

    suspension = suspension_from_args(args)
    vehicle = vehicle_from_args(args, suspension_used=suspension is not None)
    if getattr(args, "terrain", None):
        terrains = [tio.load_terrain(path) for path in args.terrain]
    else:
        terrains = _first_order_terrains(args)
    speeds, weights = parse_speeds(args.speeds), _floats("--speed-weights", args.speed_weights)
    if weights is not None and len(weights) != speeds.size:
        raise InvalidParameterError(f"--speed-weights must have one share per speed of --speeds ({speeds.size}), "
                                    f"got {len(weights)}")
    mission = MissionProfile(speeds, weights)
    # wheel numbers are checked here, in the command line's 1-based words (the library's messages
    # name 0-based indices, as its Python arguments are); a two-track vehicle's symmetric parameters
    # are per station
    sides = getattr(args, "sides", None)
    two_track = getattr(vehicle, "n_tracks", 1) == 2
    if sides is not None and not two_track:
        raise InvalidParameterError(f"--sides is for a two-track vehicle (model = \"two_track\"), got --sides {sides} "
                                    f"for a {type(vehicle).__name__}")
    by_station = two_track and sides != "per_side"
    n = vehicle.n_stations if by_station else vehicle.n_wheels
    what = "station" if by_station else "wheel"  # the parametrisation's wheels
    first = "wheel 1 = L1, 2 = R1, ..." if two_track and not by_station else f"{what} 1 = leading {what}"
    groups = None
    if args.groups is not None:
        if args.parametrisation != "grouped":
            raise InvalidParameterError(f"--groups is only used with --parametrisation grouped, got --parametrisation "
                                        f"{args.parametrisation} with --groups {args.groups!r}")
        groups = [_wheels("--groups", g) for g in args.groups.split(";")]
        if any(not g for g in groups) or sorted(i for g in groups for i in g) != list(range(n)):
            raise InvalidParameterError(f"--groups must list every {what} 1..{n} exactly once "
                                        f"({first}; groups separated by ';', none empty), "
                                        f"got {args.groups!r}")
    undamped = None if args.undamped is None else _wheels("--undamped", args.undamped)
    if undamped is not None:
        if any(i >= n for i in undamped):
            raise InvalidParameterError(f"--undamped lists {what} numbers 1..{n} ({first}), "
                                        f"got {args.undamped!r}")
        if len(set(undamped)) == n:
            raise InvalidParameterError(f"--undamped lists every {what} ({args.undamped!r}): the vehicle would have "
                                        "no damping and no stationary response")
    # each constraint's flag through its class (--min-hull-frequency 0: no limit)
    limits = {cls.keyword: cls.from_cli(getattr(args, cls.flag[2:].replace("-", "_"))) for cls in CONSTRAINT_TYPES}
    if suspension is not None and args.max_stop_contact is None and suspension.stops():
        limits["max_stop_contact"] = DEFAULT_MAX_STOP_CONTACT
    return TuningProblem(
        vehicle, terrains, mission, terrain_weights=_floats("--terrain-weights", args.terrain_weights),
        measure=args.measure, pitch_length=args.pitch_length, station=_station(args.station),
        iso_pitch_factor=args.iso_pitch_factor, travel_exceedance=args.travel_exceedance, preload=args.preload,
        **limits,
        k_bounds=_pair("--k-bounds", args.k_bounds) or DEFAULT_K_BOUNDS,
        c_bounds=_pair("--c-bounds", args.c_bounds) or DEFAULT_C_BOUNDS,
        knee_bounds=_pair("--knee-bounds", args.knee_bounds) or DEFAULT_KNEE_BOUNDS,
        parametrisation=args.parametrisation, groups=groups, undamped_wheels=undamped, solver=args.solver,
        suspension=suspension, parameters=_parameters(args), sides=sides)


# -- progress bar -----------------------------------------------------------------------------------

class Progress:
    """A one-line text progress bar on stderr (no dependency); also writes periodic checkpoints."""

    def __init__(self, total, enabled=True, stream=None, checkpoint=None, every=50):
        self.total = max(int(total), 1)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.checkpoint = checkpoint
        self.every = max(int(every), 1)
        self._last = 0.0
        self._shown = -1

    def __call__(self, info):
        if self.checkpoint is not None and info.step > 0 and info.step % self.every == 0:
            self.checkpoint(info.best_position, info.step, info.best_step, info.best_cost)
        self.update(info)
        return False

    def update(self, info):
        if not self.enabled:
            return
        frac = min(info.step / self.total, 1.0)
        now = time.perf_counter()
        decile = int(10 * frac)
        if self.tty:
            if now - self._last < 0.1 and info.step < self.total:
                return
            self._last = now
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            self.stream.write(f"\rtune [{bar}] {info.step}/{self.total} cost {info.cost:.5g} "
                              f"best {info.best_cost:.5g} |g| {info.grad_norm:.2e} {info.elapsed_s:.1f} s")
        elif decile > self._shown:
            self._shown = decile
            self.stream.write(f"tune {info.step}/{self.total} ({100 * frac:.0f} %) cost {info.cost:.5g} "
                              f"best {info.best_cost:.5g} |g| {info.grad_norm:.2e} {info.elapsed_s:.1f} s\n")
        self.stream.flush()

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


# -- checkpoints --------------------------------------------------------------------------------------

def _baseline_dict(vehicle):
    return {k: (v.tolist() if isinstance(v, np.ndarray) else float(v)) for k, v in vehicle.to_dict().items()}


def write_checkpoint(out: Path, problem, position, step, best_step, best_cost) -> None:
    """Checkpoint: the best design as TOML and a small JSON (position, step, settings), atomically."""
    from .. import io as tio

    position = np.asarray(position, dtype=float)
    vehicle, suspension = _concrete_design(problem, position)
    tio.save_vehicle(out / "checkpoint_vehicle.toml", vehicle, name=f"tuning checkpoint, step {int(step)}",
                     suspension=suspension)
    payload = dict(format=CHECKPOINT_FORMAT, version=CHECKPOINT_VERSION, step=int(step), best_step=int(best_step),
                   best_cost=float(best_cost), position=[float(x) for x in position],
                   values=[float(x) for x in problem.values_in_bounds(position)],
                   settings=problem.settings(), baseline=_baseline_dict(problem.vehicle))
    tio.atomic_write_text(out / "checkpoint.json", json.dumps(payload, indent=1) + "\n")


def read_checkpoint(out: Path, problem) -> dict:
    """The checkpoint in ``out``, checked against the problem's settings and baseline."""
    path = out / "checkpoint.json"
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise InvalidParameterError(f"--resume: no checkpoint to resume from: {path} ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise InvalidParameterError(f"--resume: checkpoint {path} is not valid JSON ({exc})") from None
    if (not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT
            or data.get("version") != CHECKPOINT_VERSION):
        raise InvalidParameterError(
            f"--resume: {path} is not a trackride tuning checkpoint (version {CHECKPOINT_VERSION})")
    settings = json.loads(json.dumps(problem.settings()))
    diff = sorted(k for k in set(settings) | set(data.get("settings", {}))
                  if settings.get(k) != data.get("settings", {}).get(k))
    if diff:
        raise InvalidParameterError(f"--resume: the checkpoint in {out} was made with other settings: {diff} differ "
                                    "(use the same options, or another --out)")
    if data.get("baseline") != json.loads(json.dumps(_baseline_dict(problem.vehicle))):
        raise InvalidParameterError(f"--resume: the checkpoint in {out} was made for another baseline vehicle "
                                    "(give the same --vehicle)")
    position = np.asarray(data.get("position", []), dtype=float)
    if position.shape != (problem.n_params,) or not np.all(np.isfinite(position)):
        raise InvalidParameterError(f"--resume: checkpoint {path} has an invalid position")
    data["position"] = position
    return data


def _concrete_design(problem, position):
    """(vehicle, suspension or None) of an unconstrained position, as numpy."""
    import jax

    values = problem.values_in_bounds(position)  # the bound itself for a parameter on it (restarts)
    from ..analysis.tuning._parametrisation import suspension_fields

    vehicle = problem.vehicle.replace(**suspension_fields(problem, problem.vehicle_from_values(values)))
    return vehicle, jax.device_get(problem.suspension_from_values(values))


def _previous_history(out: Path, before_step: int):
    path = out / "history.csv"
    if not path.exists():
        return None
    import csv

    with open(path, newline="") as fh:
        rows = list(csv.reader(line for line in fh if not line.startswith("#")))  # provenance lines
    if len(rows) < 2:
        return None
    header, body = rows[0], rows[1:]
    try:
        body = [r for r in body if int(r[0]) < before_step]
    except (ValueError, IndexError):
        return None
    return header, body


# -- outputs ------------------------------------------------------------------------------------------

def _history_rows(problem, history):
    header = ["step", "cost", "comfort", "penalty", "travel_ratio", "load_ratio", "grad_norm"]
    header += [f"{n} [{u}]" for n, u in zip(problem.parameter_names, problem.parameter_units)]
    contact = problem.suspension is not None and history.stop_contact is not None
    if contact:  # a damper curve: the largest stop-contact probability, last
        header.append("max_stop_contact")
    rows = []
    for i in range(len(history.step)):
        rows.append([int(history.step[i]), float(history.cost[i]), float(history.comfort[i]),
                     float(history.penalty[i]), float(history.travel[i]), float(history.load[i]),
                     float(history.grad_norm[i])] + [float(x) for x in history.values[i]]
                    + ([float(history.stop_contact[i])] if contact else []))
    return header, rows


def _metrics_rows(problem, result):
    from ..analysis.tuning import measure_unit
    from ..model._terrain import Terrain
    from ..outputs._registry import unit_suffix

    measure = getattr(problem, "measure_object", problem.measure)  # its unit: the registry's for a registry output
    unit = unit_suffix(measure_unit(measure))  # the registry's column rule: m/s^2 -> m_per_s2
    header = ["terrain", "sigma2_m2", "alpha_rad_per_m", "speed_m_per_s", "time_share",
              f"baseline_{problem.measure}_{unit}", f"tuned_{problem.measure}_{unit}",
              "baseline_rms_bounce_m_per_s2", "tuned_rms_bounce_m_per_s2",
              "baseline_rms_pitch_rad_per_s2", "tuned_rms_pitch_rad_per_s2",
              "baseline_max_3sigma_travel_m", "tuned_max_3sigma_travel_m",
              "baseline_max_load_ratio", "tuned_max_load_ratio"]
    b, m = result.baseline_metrics, result.metrics
    contact = getattr(m, "bump_contact", None) is not None
    if contact:  # a damper curve: the largest stop-contact probability over wheels and stops
        header += ["baseline_max_stop_contact", "tuned_max_stop_contact"]
    header.append("terrain_model")
    rows = []
    for t, ter in enumerate(problem.terrains):
        for s, v in enumerate(problem.mission.speeds):
            s2, al = (float(ter.sigma2), float(ter.alpha)) if isinstance(ter, Terrain) else (np.nan, np.nan)
            row = [t, s2, al, float(v), float(problem.mission.shares[s]),
                   float(b.comfort[t, s]), float(m.comfort[t, s]), float(b.bounce[t, s]), float(m.bounce[t, s]),
                   float(b.pitch[t, s]), float(m.pitch[t, s]), float(3 * b.deflection[t, s].max()),
                   float(3 * m.deflection[t, s].max()), float(b.load_ratio[t, s].max()),
                   float(m.load_ratio[t, s].max())]
            if contact:
                row += [_stop_contact(b)[t, s], _stop_contact(m)[t, s]]
            rows.append(row + [repr(ter)])
    return header, rows


def _stop_contact(metrics):
    """The largest stop-contact probability over wheels and stops, shape (T, S) (a damper curve)."""
    return np.maximum(np.max(metrics.bump_contact, axis=-1), np.max(metrics.rebound_contact, axis=-1))


STOP_NOTES = {
    "line_search": "\n# line_search: no step along the L-BFGS direction, nor along the gradient after a restart, "
                   "lowered the cost: it is not smooth at this design at the scale of the step (e.g. lightly damped "
                   "wheels on a bound), or it is at its rounding; the design is the best found",
}
"""What a person reads under the stopping reason where the reason alone does not say it."""


VALIDATED_DAMPER_RATIO = 4.0
"""The largest rebound / bump slope ratio of the damper curves the statistical linearisation was
checked against by nonlinear simulation (docs/nonlinear.md: 1 to 4)."""


def damper_ratio_note(problem, result) -> str:
    """A note where the tuned curve's rebound / bump slope ratio of some wheel lies outside 1 to
    ``VALIDATED_DAMPER_RATIO`` (the range its accuracy was checked over), else ""."""
    if result.suspension is None:
        return ""
    d = result.suspension.damper
    bump, rebound = (np.broadcast_to(np.asarray(x, dtype=float), (problem.vehicle.n_wheels,))
                    for x in (d.c_bump, d.c_rebound))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bump > 0, rebound / bump, np.inf)
    damped = (bump > 0) | (rebound > 0)
    outside = damped & ((ratio > VALIDATED_DAMPER_RATIO) | (ratio < 1.0))
    if not np.any(outside):
        return ""
    with np.errstate(divide="ignore"):
        i = int(np.argmax(np.where(outside, np.abs(np.log(ratio)), -1.0)))  # the farthest from 1 (in log)
    labels = getattr(problem.vehicle, "wheel_labels", None)
    wheel = labels[i] if labels is not None else str(i + 1)
    return (f"note: the tuned rebound / bump slope ratio is {ratio[i]:.3g} at wheel {wheel}, outside the 1 to "
            f"{VALIDATED_DAMPER_RATIO:g} the linearisation was checked against by nonlinear simulation "
            f"(docs/nonlinear.md); check the tuned design with simulate_nonlinear, or bound the slopes (--c-bounds)")


def summary_text(problem, result) -> str:
    """Baseline vs tuned cost, metrics, parameters and constraint report, as text."""
    from ..analysis.tuning import measure_description, measure_unit

    measure = getattr(problem, "measure_object", problem.measure)
    unit = measure_unit(measure)
    what = measure_description(measure, n_stations=len(problem.settings()["stations"]))
    b, m = result.baseline_metrics, result.metrics
    damper = "" if problem.suspension is None else (", damper curve (statistical linearisation at every terrain "
                                                    "and speed)")
    sides = "" if getattr(problem, "sides", None) is None else f", sides {problem.sides}"
    lines = [f"# suspension tuning: measure {problem.measure}, parametrisation {problem.parametrisation}{sides}, "
             f"{problem.n_params} parameters, optimizer {result.optimizer}{damper}",
             f"# {len(problem.terrains)} terrain(s), {problem.mission.speeds.size} speeds "
             f"{problem.mission.speeds.min():g}-{problem.mission.speeds.max():g} m/s; "
             f"stopped ({result.stopped_by}) after {result.steps} steps (best at step {result.best_step})"
             + (STOP_NOTES.get(result.stopped_by, "")),
             f"cost:    baseline {result.baseline_cost:.6g}  tuned {result.cost:.6g}",
             f"comfort: baseline {b.comfort_cost:.6g}  tuned {m.comfort_cost:.6g} (C / C_baseline, a ratio of "
             f"mean squares: rms ratio {float(np.sqrt(m.comfort_cost / b.comfort_cost)):.4g})",
             f"mission {what}: baseline {b.mission_comfort:.6g} {unit}  tuned {m.mission_comfort:.6g} {unit} "
             f"({100 * (m.mission_comfort / b.mission_comfort - 1):+.2f} %)",
             f"worst rms bounce: baseline {b.bounce.max():.4g}  tuned {m.bounce.max():.4g} m/s^2; "
             f"worst rms pitch: baseline {b.pitch.max():.4g}  tuned {m.pitch.max():.4g} rad/s^2",
             f"worst 3-sigma travel: baseline {3 * b.deflection.max():.4g}  tuned {3 * m.deflection.max():.4g} m; "
             f"worst load ratio: baseline {b.load_ratio.max():.4g}  tuned {m.load_ratio.max():.4g}",
             f"at rest: baseline {static_words(result.baseline_vehicle)}; tuned {static_words(result.vehicle)} "
             f"(from the rebound-stop geometry; + = stations behind the C.G. rise)"]
    if getattr(m, "bump_contact", None) is not None:
        lines.append(f"worst stop contact probability: baseline {_stop_contact(b).max():.4g}  tuned "
                     f"{_stop_contact(m).max():.4g} (Gaussian, of the linearised response)")
        demand = [float(np.max(np.abs(x.mean_deflection) + 3 * x.deflection)) for x in (b, m)]
        lines.append(f"worst mean offset + 3-sigma travel: baseline {demand[0]:.4g}  tuned {demand[1]:.4g} m "
                     f"(|mean deflection| of the linearisation + 3 rms)")
        note = damper_ratio_note(problem, result)
        if note:
            lines.append(note)
    lines.append("parameters (baseline -> tuned):")
    base_values = problem.initial_values
    for name, unit_p, v0, v1 in zip(problem.parameter_names, problem.parameter_units, base_values, result.values):
        lines.append(f"  {name:>14} {v0:12.6g} -> {v1:12.6g} {unit_p}")
    lines.append("constraints at the tuned design:")
    lines += ["  " + line for line in result.constraints.lines()]
    if problem.travel_limit is None and problem.load_fraction is None and problem.max_stop_contact is None:
        lines.append("  note: no --travel-limit or --load-fraction: the optimum usually sits at the soft end "
                     "of the bounds")
    return "\n".join(lines) + "\n"


def terrain_labels(args, problem) -> list[str]:
    """Short legend labels of the terrains: a terrain file's ``name`` (else its file name without
    the suffix), or sigma2 [m^2] and alpha [rad/m] of a first-order terrain of --sigma2/--alpha.
    The full description of each terrain is in the provenance lines of the CSV files."""
    if getattr(args, "terrain", None):
        from .. import io as tio

        return [tio.file_label(path) for path in args.terrain]
    return [f"$\\sigma^2$ = {float(t.sigma2):g} m$^2$, $\\alpha$ = {float(t.alpha):g} rad/m" for t in problem.terrains]


def write_outputs(out: Path, problem, result, previous=None, provenance=(), terrain_labels=None) -> dict:
    """Write every output file of a run; returns name -> path. Inside :func:`trackride_jax.io.file_set`
    (``cmd_tune`` writes through ``uninterrupted()``, which is one) the files are renamed into place
    together once all are written; outside one each file is still written atomically.

    ``provenance``: "key: value" lines at the top of the CSV files and of summary.txt;
    ``terrain_labels``: the legend label of each terrain in rms_vs_speed.png (default "terrain 1", ...).
    """
    from .. import io as tio
    from ..plotting._tuning import plot_cost_history, plot_rms_before_after, plot_wheel_parameters

    paths = {name: out / name for name in FILES}
    tio.save_vehicle(paths["tuned_vehicle.toml"], result.vehicle,
                     name=f"tuned ({problem.measure}, {problem.parametrisation}, step {result.best_step})",
                     suspension=result.suspension)
    header, rows = _history_rows(problem, result.history)
    history = result.history
    if previous is not None and previous[0] == header:
        rows = previous[1] + rows
        history = _merge_history(previous[1], history, problem.n_params)
    tio.write_csv(paths["history.csv"], header, rows, provenance)
    tio.write_csv(paths["metrics.csv"], *_metrics_rows(problem, result), comments=provenance)
    tio.atomic_write_text(paths["summary.txt"], "".join(f"# {line}\n" for line in provenance)
                          + summary_text(problem, result))
    tio.save_figure(plot_cost_history(history), paths["cost_history.png"])
    tio.save_figure(plot_rms_before_after(result.baseline_metrics, result.metrics, problem.measure_object,
                                          terrain_labels),
                    paths["rms_vs_speed.png"])
    tio.save_figure(plot_wheel_parameters(result.baseline_vehicle, result.vehicle, problem.suspension,
                                          result.suspension), paths["wheel_parameters.png"])
    write_checkpoint(out, problem, result.position, result.steps, result.best_step, result.cost)
    return paths


def _merge_history(previous_rows, history, n_params):
    from ..analysis.tuning import TuningHistory

    prev = np.asarray(previous_rows, dtype=float).reshape(len(previous_rows), -1)
    cols = [prev[:, i] for i in range(7)]
    merged = [np.concatenate([cols[0].astype(int), history.step])]
    for i, name in enumerate(("cost", "comfort", "penalty", "travel", "load", "grad_norm"), start=1):
        merged.append(np.concatenate([cols[i], getattr(history, name)]))
    merged.append(np.concatenate([prev[:, 7:7 + n_params], history.values], axis=0))
    if prev.shape[1] > 7 + n_params and history.stop_contact is not None:  # a damper curve's stop contact
        merged.append(np.concatenate([prev[:, 7 + n_params], history.stop_contact]))
    return TuningHistory(*merged)


# -- command --------------------------------------------------------------------------------------------

def _default_terrain_notes(problem):
    from ._common import default_terrain_note

    return sorted({default_terrain_note(t) for t in problem.terrains} - {None})


def _provenance(args, problem):
    terrains = "; ".join(repr(t) for t in problem.terrains)
    notes = _default_terrain_notes(problem)
    extra = {"terrain_note": notes[0]} if notes else {}
    if problem.suspension is not None:
        extra["damper"] = "curve (the vehicle file's [suspension] table, statistical linearisation)"
    return provenance(args, measure=problem.measure, terrains=terrains, **extra)


def cmd_pareto(args) -> int:
    """``tune --pareto travel|load``: one batched tuning over a range of limits; CSV, plot, table."""
    from .. import io as tio
    from ..analysis.tuning import pareto_curve

    out = Path(args.out)
    default = "0.2,0.45,12" if args.pareto == "travel" else "0.3,1.0,12"
    parts = (args.pareto_limits or default).split(",")
    try:
        lo, hi, count = float(parts[0]), float(parts[1]), int(parts[2])
    except (ValueError, IndexError):
        raise InvalidParameterError(f"--pareto-limits must be 'low,high,count', got {args.pareto_limits!r}") from None
    if not (0 < lo < hi and count >= 2):
        raise InvalidParameterError(f"--pareto-limits needs 0 < low < high and count >= 2, got {args.pareto_limits!r}")
    problem = problem_from_args(args)
    curve = pareto_curve(problem, args.pareto, np.linspace(lo, hi, count), max_steps=max(int(args.steps), 1))
    rows = curve.rows()
    header = list(rows[0])
    with uninterrupted():  # both files or neither
        tio.write_csv(out / f"pareto_{args.pareto}.csv", header, [[r[h] for h in header] for r in rows],
                      comments=_provenance(args, problem))
        tio.save_figure(curve.plot(), out / f"pareto_{args.pareto}.png")
    unit = "m" if args.pareto == "travel" else ""
    print(f"# optimal comfort against the {'3-sigma travel limit' if args.pareto == 'travel' else 'wheel-load fraction'}"
          f" ({len(rows)} optima, one batched L-BFGS run, {curve.steps} steps)")
    print(f"{'limit':>9} {'C/C0':>8} {'worst':>9}  met")
    for r in range(curve.limits.size):
        print(f"{curve.limits[r]:9.4g}{unit} {curve.comfort_cost[r]:8.4f} {curve.worst[r]:9.4g}{unit}  "
              f"{'yes' if curve.feasible[r] else 'NO (not reachable within the bounds)'}")
    print(f"# written to {out}/pareto_{args.pareto}.csv and .png")
    return 0


def cmd_tune(args) -> int:
    """Tune, print baseline vs tuned, write the files; 130 when interrupted (best so far written)."""
    from ..analysis.tuning import OPTIMIZERS, tune

    if args.pareto:
        return cmd_pareto(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"--out must be a directory, but {str(out)!r} is a file")
    if args.steps < 0:
        raise InvalidParameterError(f"--steps must be >= 0, got {args.steps}")
    if args.optimizer not in OPTIMIZERS:
        raise InvalidParameterError(f"unknown optimizer {args.optimizer!r}; valid choices are {list(OPTIMIZERS)}")
    if args.resume and not (out / "checkpoint.json").is_file():
        raise InvalidParameterError(f"--resume: no checkpoint to resume from in {str(out)!r} "
                                    "(expected checkpoint.json)")
    if not args.resume and (out / "checkpoint.json").is_file() and not args.overwrite:
        raise InvalidParameterError(f"--out: {str(out)!r} holds a tuning checkpoint; pass --resume to continue it, "
                                    "--overwrite to start afresh there, or another --out")
    problem = problem_from_args(args)
    for note in _default_terrain_notes(problem):
        print(f"# note: {note}")
    start, offset, previous = None, 0, None
    if args.resume:
        ckpt = read_checkpoint(out, problem)
        start, offset = ckpt["position"], int(ckpt["step"])
        previous = _previous_history(out, offset)
        print(f"# resuming from {out / 'checkpoint.json'} at step {offset} (best cost {ckpt['best_cost']:.6g})")
    max_steps = max(int(args.steps), offset)
    out.mkdir(parents=True, exist_ok=True)

    def checkpoint(position, step, best_step, best_cost):
        write_checkpoint(out, problem, position, step, best_step, best_cost)

    progress = Progress(max_steps, enabled=not args.quiet and max_steps - offset >= 20, checkpoint=checkpoint,
                        every=args.checkpoint_every)
    try:
        result = tune(problem, args.optimizer, max_steps=max_steps, learning_rate=args.learning_rate, start=start,
                      step_offset=offset, callback=progress)
    finally:
        progress.close()
    with uninterrupted():  # the whole set of files (Ctrl-C there waits for it)
        paths = write_outputs(out, problem, result, previous, _provenance(args, problem), terrain_labels(args, problem))
    print(summary_text(problem, result), end="")
    if result.stopped_by == "interrupted":
        print(f"# interrupted at step {result.steps}: the best result so far (step {result.best_step}) is written; "
              f"continue with --resume --out {out}")
    print("# written:")
    for path in paths.values():
        print(f"  {path}")
    if result.stopped_by == "interrupted":
        return EXIT_INTERRUPTED
    if not result.constraints.all_met:
        n = sum(not it.met for it in result.constraints.items)
        if result.converged:
            why = "the constraints cannot all be met within the bounds; relax them or widen the bounds"
        else:
            why = (f"the optimiser stopped ({result.stopped_by}) before converging, so they may still be met: "
                   f"continue with --resume --out {out} (or more --steps), or relax the constraints")
        print(f"trackride tune: the tuned design violates {n} constraint(s) (listed as VIOLATED above): {why}",
              file=sys.stderr)
        return EXIT_INFEASIBLE
    return 0
