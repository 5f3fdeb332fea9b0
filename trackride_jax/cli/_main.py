"""The ``trackride`` command line. Parses arguments, calls the library, writes files.

    trackride rms [--vehicle FILE] [--speeds 1:18:1] [--sigma2 0.01] [--alpha 1.5]
                  [--k-s N/m] [--c-s Ns/m] [--formulation exact|paper] [--out FILE.csv]
    trackride reproduce [--out DIR] [--quick] [--seed N]
    trackride metrics [--vehicle FILE] [--speeds ...] [--station X] [--travel-limit M] [--out DIR]
    trackride psd [--vehicle FILE] --speed V [--metric NAME] [--fmax HZ] [--out DIR]
    trackride modes [--vehicle FILE] [--out DIR]
    trackride sensitivity [--vehicle FILE] [--speeds ...] [--outputs bounce,pitch,...] [--out DIR]
    trackride tune [--vehicle FILE] [--measure hull|iso|absorbed_power] [--steps N] [--out DIR] [--resume]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .. import io as tio
from .._errors import InvalidParameterError
from ..outputs._response import rms_hull_accelerations
from ..model._terrain import Terrain
from ..model._vehicle import paper_vehicle


def parse_speeds(text: str) -> np.ndarray:
    """Speeds [m/s] from ``"start:stop:step"`` (stop included) or ``"v1,v2,..."``."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if not step > 0:
                raise ValueError
            return np.arange(start, stop + 0.5 * step, step)
        return np.array([float(p) for p in text.split(",")])
    except ValueError:
        raise InvalidParameterError(
            f"--speeds must be 'start:stop:step' (step > 0) or a comma list of speeds in m/s, got {text!r}") from None


def _vehicle_from_args(args):
    if args.vehicle:
        vehicle = tio.load_vehicle(args.vehicle)
    else:
        vehicle = paper_vehicle()
    changes = {}
    if args.k_s is not None:
        changes["k_s"] = args.k_s
    if args.c_s is not None:
        changes["c_s"] = args.c_s
    return vehicle.replace(**changes) if changes else vehicle


SOLVER_CHOICES = ("auto", "modal", "bartels-stewart", "kronecker")


def _add_common(p, solver=True):
    p.add_argument("--vehicle", help="vehicle TOML file (default: the paper's vehicle)")
    p.add_argument("--k-s", type=float, help="override suspension stiffness for all wheels [N/m]")
    p.add_argument("--c-s", type=float, help="override suspension damping for all wheels [N s/m]")
    p.add_argument("--sigma2", type=float, default=0.01, help="terrain variance [m^2] (default 0.01)")
    p.add_argument("--alpha", type=float, default=1.5, help="terrain coefficient [rad/m] (default 1.5)")
    p.add_argument("--formulation", default="exact", help="exact (default) or paper (eq. 12 as printed)")
    if solver:
        p.add_argument("--solver", default="auto", choices=SOLVER_CHOICES,
                       help="auto (default: per design the modal closed form where it is exact, else block elimination), modal, bartels-stewart or kronecker")


def cmd_rms(args) -> int:
    vehicle = _vehicle_from_args(args)
    terrain = Terrain(args.sigma2, args.alpha)
    speeds = parse_speeds(args.speeds)
    res = rms_hull_accelerations(vehicle, terrain, speeds, formulation=args.formulation, solver=args.solver)
    bounce, pitch = np.asarray(res.bounce), np.asarray(res.pitch)
    header = ["speed_m_per_s", "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2"]
    rows = list(zip(speeds, bounce, pitch))
    if args.out:
        tio.write_csv(args.out, header, rows)
    print(f"# rms hull accelerations, {args.formulation} formulation, sigma2={args.sigma2} m^2, alpha={args.alpha} rad/m")
    print(f"{'speed [m/s]':>12} {'bounce [m/s^2]':>15} {'pitch [rad/s^2]':>16}")
    for v, b, p in rows:
        print(f"{v:12.3f} {b:15.6f} {p:16.6f}")
    if args.out:
        print(f"# written to {args.out}")
    return 0


REPRODUCE_FILES = ("figure2_bounce.png", "figure3_pitch.png", "time_history.png", "paper_study.csv",
                   "monte_carlo.csv", "report.md")


def run_reproduce(out_dir="paper_study", quick: bool = False, seed: int = 0):
    """Run the paper study and write its files into ``out_dir`` (each atomically).

    Files: figure2_bounce.png, figure3_pitch.png, time_history.png, paper_study.csv (sigma2
    [m^2], k_s [N/m], speed [m/s], formulation, rms bounce [m/s^2], rms pitch [rad/s^2]),
    monte_carlo.csv and report.md. ``quick`` uses the reduced grid ``QUICK_SETTINGS``.

    Returns:
        (PaperStudy result, dict file name -> Path).
    """
    from pathlib import Path

    from ..analysis._paper_study import QUANTITIES, QUICK_SETTINGS, UNITS, paper_study, paper_study_report
    from ..plotting._figures import plot_paper_figure, plot_time_history

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"--out must be a directory, but {str(out)!r} is a file")
    result = paper_study(seed=seed, **(QUICK_SETTINGS if quick else {}))
    paths = {name: out / name for name in REPRODUCE_FILES}

    rows = []
    for i, s2 in enumerate(result.sigma2s):
        for k, ks in enumerate(result.stiffnesses):
            for formulation in ("exact", "paper"):
                res = getattr(result, formulation)
                for j, v in enumerate(result.speeds):
                    rows.append([float(s2), float(ks), float(v), formulation,
                                 float(res.bounce[i, k, j]), float(res.pitch[i, k, j])])
    tio.write_csv(paths["paper_study.csv"], ["sigma2_m2", "k_s_N_per_m", "speed_m_per_s", "formulation",
                                            "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2"], rows)

    mc = result.monte_carlo
    mc_rows = []
    if mc is not None:
        for m, v in enumerate(mc.speeds):
            for q, quantity in enumerate(QUANTITIES):
                mc_rows.append([float(v), float(mc.sigma2), float(mc.k_s), quantity, UNITS[quantity],
                                float(mc.rms[m, q]), float(mc.ci_low[m, q]), float(mc.ci_high[m, q]),
                                float(mc.confidence), mc.runs, float(mc.duration), mc.seed,
                                float(mc.exact[m, q]), float(mc.paper[m, q]),
                                int(mc.covers_exact[m, q]), int(mc.covers_paper[m, q]),
                                " ".join(repr(float(x)) for x in mc.lags_used[m])])
    tio.write_csv(paths["monte_carlo.csv"],
                  ["speed_m_per_s", "sigma2_m2", "k_s_N_per_m", "quantity", "unit", "mc_rms", "ci_low", "ci_high",
                   "confidence", "runs", "duration_s", "seed", "exact_rms_at_lags_used", "paper_rms_at_lags_used",
                   "ci_covers_exact", "ci_covers_paper", "lags_used_m"], mc_rows)

    tio.save_figure(plot_paper_figure(result, "bounce"), paths["figure2_bounce.png"])
    tio.save_figure(plot_paper_figure(result, "pitch"), paths["figure3_pitch.png"])
    if result.history is not None:
        tio.save_figure(plot_time_history(result.history, speed=result.history_speed), paths["time_history.png"])
    else:  # pragma: no cover - paper_study always simulates a history here
        del paths["time_history.png"]
    tio.atomic_write_text(paths["report.md"], paper_study_report(result))
    return result, paths


def cmd_reproduce(args) -> int:
    from ..analysis._paper_study import claims_headline

    result, paths = run_reproduce(args.out, quick=args.quick, seed=args.seed)
    print(f"# paper study{' (quick grid)' if args.quick else ''}: claims check")
    print(claims_headline(result))
    print("# written:")
    for path in paths.values():
        print(f"  {path}")
    return 0


def _station(text):
    try:
        return float(text)
    except ValueError:
        return text  # a station name; checked by the library


def cmd_metrics(args) -> int:
    from pathlib import Path

    from ..outputs import _metrics as m
    from ..plotting._figures import plot_metric_vs_speed

    vehicle = _vehicle_from_args(args)
    terrain = Terrain(args.sigma2, args.alpha)
    speeds = parse_speeds(args.speeds)
    station = _station(args.station)
    kw = dict(formulation=args.formulation, solver=args.solver)
    hull = rms_hull_accelerations(vehicle, terrain, speeds, **kw)
    seat = np.asarray(m.rms_station_acceleration(vehicle, terrain, speeds, station, **kw))[:, 0]
    iso = m.iso_weighted_rms(vehicle, terrain, speeds, station, **kw)
    wk, we = np.asarray(iso.vertical)[:, 0], np.asarray(iso.pitch)
    power = np.asarray(m.absorbed_power(vehicle, terrain, speeds, station, **kw))[:, 0]
    defl = np.asarray(m.rms_suspension_deflection(vehicle, terrain, speeds, **kw))
    exceed = np.asarray(m.travel_exceedance_probability(vehicle, terrain, speeds, args.travel_limit, **kw))
    load = m.wheel_load(vehicle, terrain, speeds, **kw)
    ratio = np.asarray(load.ratio)
    wacc = np.asarray(m.rms_wheel_acceleration(vehicle, terrain, speeds, **kw))
    limit = m.ride_limiting_speed(vehicle, terrain, args.power_limit, station,
                                  speed_range=(float(speeds.min()), float(speeds.max())), **kw)
    n = vehicle.n_wheels
    header = (["speed_m_per_s", "rms_bounce_m_per_s2", "rms_pitch_rad_per_s2", "rms_station_accel_m_per_s2",
               "wk_weighted_m_per_s2", "we_weighted_pitch_rad_per_s2", "absorbed_power_W", "comfort_reaction"]
              + [f"rms_deflection_{i + 1}_m" for i in range(n)]
              + [f"p_travel_exceeded_{i + 1}" for i in range(n)]
              + [f"load_ratio_{i + 1}" for i in range(n)]
              + [f"rms_wheel_accel_{i + 1}_m_per_s2" for i in range(n)])
    rows = []
    for j, v in enumerate(speeds):
        rows.append([float(v), float(hull.bounce[j]), float(hull.pitch[j]), float(seat[j]), float(wk[j]),
                     float(we[j]), float(power[j]), m.comfort_reaction(wk[j])]
                    + [float(x) for x in defl[j]] + [float(x) for x in exceed[j]]
                    + [float(x) for x in ratio[j]] + [float(x) for x in wacc[j]])
    print(f"# ride metrics at station {args.station} (x [m] from the C.G., rearwards +), "
          f"sigma2={args.sigma2} m^2, alpha={args.alpha} rad/m, {args.formulation} formulation")
    print(f"{'V [m/s]':>8} {'bounce':>8} {'pitch':>8} {'station':>8} {'Wk':>8} {'We':>8} {'AP [W]':>8} "
          f"{'max defl [m]':>12} {'max P(exc)':>10} {'max load ratio':>14}  comfort (ISO 2631-1 C)")
    for j, v in enumerate(speeds):
        print(f"{v:8.2f} {float(hull.bounce[j]):8.3f} {float(hull.pitch[j]):8.3f} {seat[j]:8.3f} {wk[j]:8.3f} "
              f"{we[j]:8.3f} {power[j]:8.3f} {defl[j].max():12.4f} {exceed[j].max():10.3g} {ratio[j].max():14.3f}"
              f"  {m.comfort_reaction(wk[j])}")
    print(f"# ride-limiting speed ({args.power_limit:g} W): {limit.message}")
    if args.out:
        out = Path(args.out)
        tio.write_csv(out / "metrics.csv", header, rows)
        wheels = [f"wheel {i + 1}" for i in range(n)]
        figures = {
            "weighted_acceleration.png": plot_metric_vs_speed(
                speeds, np.stack([seat, wk], axis=1), "acceleration at station [m/s$^2$]",
                ["unweighted rms", "ISO 2631-1 Wk-weighted rms"], "Vertical acceleration at the station"),
            "absorbed_power.png": plot_metric_vs_speed(speeds, power, "absorbed power [W]", None,
                                                       f"Absorbed power; {limit.message}"),
            "suspension_deflection.png": plot_metric_vs_speed(speeds, defl, "rms suspension deflection [m]", wheels,
                                                              "Suspension deflection per wheel"),
            "wheel_load_ratio.png": plot_metric_vs_speed(speeds, ratio, "rms dynamic load / static load [-]", wheels,
                                                         "Road holding per wheel"),
        }
        for name, fig in figures.items():
            tio.save_figure(fig, out / name)
        print(f"# written to {out}/: metrics.csv, " + ", ".join(figures))
    return 0


def cmd_psd(args) -> int:
    from pathlib import Path

    from ..outputs import _metrics as m
    from ..plotting._figures import plot_psd

    vehicle = _vehicle_from_args(args)
    terrain = Terrain(args.sigma2, args.alpha)
    if not args.fmax > 0:
        raise InvalidParameterError(f"--fmax must be positive [Hz], got {args.fmax!r}")
    if int(args.points) < 2:
        raise InvalidParameterError(f"--points must be an integer >= 2, got {args.points!r}")
    omega = np.linspace(0.0, 2 * np.pi * args.fmax, int(args.points))
    psd = np.asarray(m.metric_psd(vehicle, terrain, args.speed, omega, args.metric, _station(args.station)))
    unit = m.PSD_METRICS[args.metric][2]
    k = psd.shape[1]
    labels = [f"{args.metric}" if k == 1 else f"{args.metric} {i + 1}" for i in range(k)]
    header = ["frequency_Hz"] + [f"{lab.replace(' ', '_')}_one_sided_per_Hz" for lab in labels]
    one_sided = 4 * np.pi * psd
    rows = [[float(omega[i] / (2 * np.pi))] + [float(x) for x in one_sided[i]] for i in range(len(omega))]
    var = np.trapezoid(one_sided, omega / (2 * np.pi), axis=0)
    print(f"# one-sided PSD of {args.metric} [{unit}^2/Hz] at V={args.speed} m/s; "
          f"integral to {args.fmax:g} Hz: " + ", ".join(f"{x:.4g}" for x in var))
    out = Path(args.out)
    tio.write_csv(out / f"psd_{args.metric}.csv", header, rows)
    tio.save_figure(plot_psd(omega, psd, f"one-sided PSD [({unit})$^2$/Hz]", labels if k > 1 else None,
                             f"{args.metric} at V = {args.speed:g} m/s"), out / f"psd_{args.metric}.png")
    print(f"# written to {out}/psd_{args.metric}.csv and .png")
    return 0


def cmd_modes(args) -> int:
    from pathlib import Path

    from ..outputs import _metrics as m
    from ..plotting._figures import plot_mode_shapes

    vehicle = _vehicle_from_args(args)
    table = m.modal_analysis(vehicle)
    header = ["mode", "kind", "natural_frequency_Hz", "damped_frequency_Hz", "damping_ratio"]
    rows = [[r["mode"], r["kind"], r["natural_frequency_hz"], r["damped_frequency_hz"], r["damping_ratio"]]
            for r in table.rows()]
    print(f"{'mode':>4}  {'kind':<12} {'f_n [Hz]':>9} {'f_d [Hz]':>9} {'zeta':>6}")
    for r in rows:
        print(f"{r[0]:4d}  {r[1]:<12} {r[2]:9.3f} {r[3]:9.3f} {r[4]:6.3f}")
    if args.out:
        out = Path(args.out)
        tio.write_csv(out / "modes.csv", header, rows)
        tio.save_figure(plot_mode_shapes(table, np.asarray(vehicle.wheel_x)), out / "modes.png")
        print(f"# written to {out}/modes.csv and modes.png")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="trackride", description="Stationary ride response of tracked vehicles.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rms", help="rms hull bounce and pitch accelerations over a speed range")
    _add_common(p)
    p.add_argument("--speeds", default="1:18:1", help="'start:stop:step' or 'v1,v2,...' [m/s] (default 1:18:1)")
    p.add_argument("--out", help="write the table as CSV to this file")
    p.set_defaults(func=cmd_rms)
    p = sub.add_parser("reproduce", help="reproduce the paper's study (Figures 2-3) and check its claims")
    p.add_argument("--out", default="paper_study", help="output directory (default: paper_study)")
    p.add_argument("--quick", action="store_true", help="reduced grid and Monte-Carlo (for tests)")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte-Carlo simulations (default 0)")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("metrics", help="ride metrics over speed: weighted acceleration, absorbed power, "
                                       "deflection, wheel load")
    _add_common(p)
    p.add_argument("--speeds", default="1:18:1", help="'start:stop:step' or 'v1,v2,...' [m/s] (default 1:18:1)")
    p.add_argument("--station", default="cg",
                   help="x [m from the C.G., rearwards +] or cg|leading_wheel|trailing_wheel (default cg)")
    p.add_argument("--travel-limit", type=float, default=0.25, help="suspension travel limit [m] (default 0.25)")
    p.add_argument("--power-limit", type=float, default=6.0, help="absorbed-power ride limit [W] (default 6)")
    p.add_argument("--out", help="directory for metrics.csv and PNG plots")
    p.set_defaults(func=cmd_metrics)

    p = sub.add_parser("psd", help="power spectral density of a metric at one speed (CSV + PNG)")
    _add_common(p, solver=False)  # a PSD needs no Lyapunov solve
    p.add_argument("--speed", type=float, default=10.0, help="vehicle speed [m/s] (default 10)")
    p.add_argument("--metric", default="station_acceleration",
                   help="station_acceleration|wk_vertical|absorbed_power|pitch_acceleration|we_pitch|"
                        "suspension_deflection|dynamic_wheel_load|wheel_acceleration")
    p.add_argument("--station", default="cg", help="station for the station metrics (default cg)")
    p.add_argument("--fmax", type=float, default=30.0, help="highest frequency [Hz] (default 30)")
    p.add_argument("--points", type=int, default=3001, help="frequency points (default 3001)")
    p.add_argument("--out", default="psd", help="output directory (default psd)")
    p.set_defaults(func=cmd_psd)

    p = sub.add_parser("modes", help="natural frequencies, damping ratios and mode shapes")
    p.add_argument("--vehicle", help="vehicle TOML file (default: the paper's vehicle)")
    p.add_argument("--k-s", type=float, help="override suspension stiffness for all wheels [N/m]")
    p.add_argument("--c-s", type=float, help="override suspension damping for all wheels [N s/m]")
    p.add_argument("--out", help="directory for modes.csv and modes.png")
    p.set_defaults(func=cmd_modes)

    from ._sensitivity import add_parser as add_sensitivity
    from ._tune import add_parser as add_tune

    add_sensitivity(sub)
    add_tune(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (InvalidParameterError, ValueError) as exc:
        print(f"trackride: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
