"""Suspension tuning (trackride_jax.analysis.tuning, _cli_tuning, plotting_tuning).

Small cases (three wheels, three speeds) so that the file runs in well under a minute and a
half on two cores; every number is checked against the plain core API, scipy or finite
differences, not against the tuning code itself.
"""

import argparse
import csv
import json
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import vehicle_n3
from scipy.optimize import minimize

import trackride_jax as tr
from trackride_jax import io as tio
from trackride_jax.analysis import tuning as tu
from trackride_jax.analysis.tuning._cost import _cost_at_position, optimistic_static
from trackride_jax.cli import _tune as ct

SPEEDS = (3.0, 8.0, 14.0)
TERRAIN = tr.Terrain(0.01, 1.5)
TRAVEL = 0.33  # m: the damped three-wheel vehicle exceeds it at 8 m/s (0.336 m)


def damped_n3():
    return vehicle_n3().replace(c_s=[12000.0, 8000.0, 9000.0])


def hull_mean_square(vehicle, terrain, speeds, weights, r):
    """The hull measure through the public core API: sum_s w_s (bounce^2 + r^2 pitch^2)."""
    acc = tr.rms_hull_accelerations(vehicle, terrain, np.asarray(speeds))
    return float(np.sum(np.asarray(weights) * (np.asarray(acc.bounce) ** 2 + r**2 * np.asarray(acc.pitch) ** 2)))


@pytest.fixture(scope="module")
def problem():
    return tu.TuningProblem(damped_n3(), TERRAIN, tu.MissionProfile(SPEEDS), travel_limit=TRAVEL)


@pytest.fixture(scope="module")
def tuned(problem):
    return tu.tune(problem, "adam", max_steps=150)


# -- the cost is the documented function of the core's metrics -------------------------------------

def test_baseline_metrics_equal_core_api(problem):
    assert problem.solver.name == "auto"  # the package default: modal where exact, decided per design
    v = damped_n3()
    m = problem.baseline_metrics
    acc = tr.rms_hull_accelerations(v, TERRAIN, np.asarray(SPEEDS))
    np.testing.assert_allclose(m.bounce[0], acc.bounce, rtol=1e-10)
    np.testing.assert_allclose(m.pitch[0], acc.pitch, rtol=1e-10)
    np.testing.assert_allclose(m.deflection[0], tr.rms_suspension_deflection(v, TERRAIN, np.asarray(SPEEDS)),
                               rtol=1e-10)
    np.testing.assert_allclose(m.load_ratio[0], tr.wheel_load(v, TERRAIN, np.asarray(SPEEDS)).ratio, rtol=1e-10)
    r = np.sqrt(float(v.hull_pitch_inertia) / float(v.hull_mass))  # documented default pitch length
    assert problem.pitch_length == pytest.approx(r)
    ms = hull_mean_square(v, TERRAIN, SPEEDS, np.full(3, 1 / 3), r)
    assert m.mission_comfort == pytest.approx(np.sqrt(ms), rel=1e-10)
    assert m.comfort_cost == pytest.approx(1.0, rel=1e-12)
    limit_ratio = 3 * np.asarray(tr.rms_suspension_deflection(v, TERRAIN, np.asarray(SPEEDS))) / TRAVEL
    expected_penalty = 1e3 * np.sum(np.maximum(limit_ratio - 1 + 0.01, 0.0) ** 2)  # documented defaults
    assert expected_penalty > 0
    assert m.penalty == pytest.approx(expected_penalty, rel=1e-9)
    # the cost is comfort + penalty exactly; against the core API it agrees as well as the penalty does
    assert m.cost == pytest.approx(m.comfort_cost + m.penalty, rel=1e-14)
    assert m.cost == pytest.approx(1.0 + expected_penalty, rel=1e-9)


def test_iso_and_absorbed_power_measures_equal_core_api():
    v = damped_n3()
    terrains = [tr.Terrain(0.01, 1.5), tr.Terrain(0.02, 0.6)]
    speeds = np.asarray(SPEEDS)
    p = tu.TuningProblem(v, terrains, tu.MissionProfile(SPEEDS, [1.0, 2.0, 1.0]), terrain_weights=[3.0, 1.0],
                         measure="iso", station=0.5, iso_pitch_factor=0.4)
    assert p.solver.name == "auto"  # Wk and We share poles (repeated eigenvalues): auto takes block elimination
    # tune's modal-only step solves one system per filter copy there (Wk's, We's): its value and gradient
    # equal the full cost's (Bartels-Stewart on the combined system): measured 2e-13 / 1.3e-12 apart
    fast = optimistic_static(p.static, p.vehicle, p.data["stations"])
    u = jnp.asarray(p.initial_position())
    got = jax.value_and_grad(lambda x: _cost_at_position(fast, p.data, x))(u)
    ref = jax.value_and_grad(lambda x: _cost_at_position(p.static, p.data, x))(u)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-12)
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-9, atol=1e-12 * np.max(np.abs(ref[1])))
    total = 0.0
    for t, ter in enumerate(terrains):
        iso = tr.iso_weighted_rms(v, ter, speeds, station=0.5)
        ms = np.mean(np.asarray(iso.vertical) ** 2, axis=-1) + 0.4**2 * np.asarray(iso.pitch) ** 2
        np.testing.assert_allclose(p.baseline_metrics.comfort[t], np.sqrt(ms), rtol=1e-10)
        total += [0.75, 0.25][t] * np.sum(np.array([0.25, 0.5, 0.25]) * ms)
    assert p.baseline_metrics.mission_comfort == pytest.approx(np.sqrt(total), rel=1e-10)
    station = [0.5, "leading_wheel"]  # several stations: their mean
    p = tu.TuningProblem(v, terrains, tu.MissionProfile(SPEEDS), measure="absorbed_power", station=station)
    assert p.solver.name == "auto"  # two identical filter copies: block elimination
    assert optimistic_static(p.static, p.vehicle, p.data["stations"]) is not None  # one system per station
    for t, ter in enumerate(terrains):
        ref = np.mean(np.asarray(tr.absorbed_power(v, ter, speeds, station=station)), axis=-1)
        np.testing.assert_allclose(p.baseline_metrics.comfort[t], ref, rtol=1e-10)


def test_parametrisations_and_undamped_wheels():
    v = vehicle_n3()  # wheel 1 has no damper: c stays 0 there, with no parameter
    p = tu.TuningProblem(v, TERRAIN, tu.MissionProfile(SPEEDS), parametrisation="grouped", groups=[[0], [1, 2]])
    assert p.undamped_wheels == (1,)
    assert p.parameter_names == ("k_s[1]", "k_s[2,3]", "c_s[1]", "c_s[3]")  # labels: wheel 1 = leading
    design = p.vehicle_from_values([6e4, 8e4, 1e4, 2e4])
    np.testing.assert_array_equal(design.k_s, [6e4, 8e4, 8e4])
    np.testing.assert_array_equal(design.c_s, [1e4, 0.0, 2e4])
    np.testing.assert_allclose(p.initial_values, [9e4, np.sqrt(7e4 * 1.1e5), 12000.0, 9000.0], rtol=1e-12)
    shared = tu.TuningProblem(v, TERRAIN, tu.MissionProfile(SPEEDS), parametrisation="shared",
                              undamped_wheels=[1, 2])
    assert shared.parameter_names == ("k_s", "c_s[1]")
    indep = tu.TuningProblem(v, TERRAIN, tu.MissionProfile(SPEEDS))
    assert indep.parameter_names == ("k_s[1]", "k_s[2]", "k_s[3]", "c_s[1]", "c_s[3]")
    # the box map keeps every position inside the bounds
    for u in (-50.0, 0.0, 50.0):
        values = np.asarray(indep.values_from_position(np.full(indep.n_params, u)))
        assert np.all(values >= indep.lower * (1 - 1e-12)) and np.all(values <= indep.upper * (1 + 1e-12))


# -- gradient ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", ["auto", "bartels-stewart"])  # auto: the modal form here
def test_cost_gradient_matches_fourth_order_finite_differences(solver):
    # travel and wheel-load penalties active on some (terrain, speed, wheel) items, inactive on others,
    # each at least a few per cent away from its kink
    p = tu.TuningProblem(vehicle_n3(), TERRAIN, tu.MissionProfile(SPEEDS), travel_limit=[0.31, 1.5, 0.31],
                         load_fraction=8.0, solver=solver)
    assert p.solver.name == solver
    x = p.initial_values
    assert p.baseline_metrics.penalty > 0
    value_and_grad = jax.jit(jax.value_and_grad(p.objective_from_values))  # one compile for both
    f = lambda values: value_and_grad(jnp.asarray(values))[0]
    grad = np.asarray(value_and_grad(jnp.asarray(x))[1])
    fd = np.zeros_like(x)
    for i in range(x.size):
        h = 1e-4 * x[i]
        e = np.zeros_like(x)
        e[i] = h
        fd[i] = (float(f(x - 2 * e)) - 8 * float(f(x - e)) + 8 * float(f(x + e)) - float(f(x + 2 * e))) / (12 * h)
    scaled_ad, scaled_fd = grad * x, fd * x  # d cost / d log value: comparable across N/m and N s/m
    assert np.linalg.norm(scaled_fd - scaled_ad) <= 1e-6 * np.linalg.norm(scaled_ad)
    np.testing.assert_allclose(scaled_fd, scaled_ad, rtol=1e-6, atol=1e-6 * np.abs(scaled_ad).max())


# -- optimisation --------------------------------------------------------------------------------------

def test_cost_decreases_and_constraints_hold(problem, tuned):
    h = tuned.history
    assert h.step[0] == 0 and h.step[-1] == 150 and len(h.step) == 151
    assert h.cost[0] == pytest.approx(problem.baseline_metrics.cost, rel=1e-9)
    assert tuned.cost == pytest.approx(h.cost.min(), rel=1e-12)
    assert tuned.cost < 0.85 * tuned.baseline_cost
    assert np.mean(h.cost[-10:]) < np.mean(h.cost[:10])
    assert tuned.stopped_by == "max_steps" and not tuned.converged
    assert tuned.constraints.all_met
    assert [it.kind for it in tuned.constraints.items] == ["travel"] * 3
    # constraints re-checked through the core API
    sigma = np.asarray(tr.rms_suspension_deflection(tuned.vehicle, TERRAIN, np.asarray(SPEEDS)))
    assert np.all(3 * sigma <= TRAVEL)
    for it in tuned.constraints.items:
        assert it.value == pytest.approx(3 * sigma[:, it.wheel].max(), rel=1e-10)
        assert it.margin == pytest.approx(1 - it.value / TRAVEL)
    # bounds hold
    assert np.all((tuned.values > problem.lower) & (tuned.values < problem.upper))


def test_tuned_design_beats_baseline_through_core_api(problem, tuned):
    w = np.full(3, 1 / 3)
    r = problem.pitch_length
    before = hull_mean_square(damped_n3(), TERRAIN, SPEEDS, w, r)
    after = hull_mean_square(tuned.vehicle, TERRAIN, SPEEDS, w, r)
    assert after < 0.85 * before
    assert after / before == pytest.approx(tuned.metrics.comfort_cost, rel=1e-10)
    # other fields untouched, k_s / c_s changed
    for field in ("hull_mass", "hull_pitch_inertia", "wheel_mass", "wheel_x", "k_w", "k_tt"):
        np.testing.assert_array_equal(getattr(tuned.vehicle, field), getattr(damped_n3(), field))
    assert not np.allclose(tuned.vehicle.k_s, damped_n3().k_s)


def test_tuning_is_deterministic(problem, tuned):
    again = tu.tune(problem, "adam", max_steps=150)
    np.testing.assert_array_equal(again.history.cost, tuned.history.cost)
    np.testing.assert_array_equal(again.values, tuned.values)


def test_scipy_lbfgsb_reaches_the_same_optimum():
    # per-wheel k_s and c_s on a longer-wave terrain: the optimum has every k_s on its lower bound and
    # every c_s interior (set by the travel penalty): the box map approaches the bound, L-BFGS-B sits
    # on it. The problem has the structure of the module's ``problem`` (only terrain and limit differ:
    # traced data), so both optimisers reuse its compiled steps (the Adam fixture's, the CLI tests').
    p = tu.TuningProblem(damped_n3(), tr.Terrain(0.01, 0.3), tu.MissionProfile(SPEEDS), travel_limit=0.3)
    assert p.n_params == 6

    def fun(log_values):
        value, grad = p.objective_log_and_grad(log_values)
        return float(value), np.asarray(grad, dtype=float)

    ref = minimize(fun, np.log(p.initial_values), jac=True, method="L-BFGS-B",
                   bounds=list(zip(np.log(p.lower), np.log(p.upper))), options=dict(ftol=1e-13, gtol=1e-10))
    ref_values = np.exp(ref.x)
    np.testing.assert_allclose(ref_values[:3], p.lower[:3], rtol=1e-12)  # k_s on the bound
    assert np.all((ref_values[3:] > 1.01 * p.lower[3:]) & (ref_values[3:] < 0.99 * p.upper[3:]))  # c_s interior
    adam = tu.tune(p, "adam", max_steps=1500)  # Adam only approaches the bound: 3e-5 here
    np.testing.assert_allclose(adam.values, ref_values, rtol=1e-4)
    assert adam.cost == pytest.approx(ref.fun, rel=1e-6)
    # on stationarity (ftol off): the relative-change rule can stop first, and whether it does
    # depends on rounding (measured: at step 73, the cost 1e-13 and the values 3e-7 from scipy's:
    # the c_s valley is flat); the gradient test pins the values (1e-8 here, at step 73-78)
    lbfgs = tu.tune(p, "lbfgs", max_steps=120, ftol=0)
    assert lbfgs.optimizer == "lbfgs" and lbfgs.stopped_by == "gtol" and lbfgs.converged
    np.testing.assert_allclose(lbfgs.values, ref_values, rtol=1e-7)
    assert lbfgs.cost == pytest.approx(ref.fun, rel=1e-10)


def test_keyboard_interrupt_keeps_best_and_resume_continues(problem):
    def stop_at_10(info):
        if info.step == 10:
            raise KeyboardInterrupt

    part = tu.tune(problem, "adam", max_steps=60, callback=stop_at_10)
    assert part.stopped_by == "interrupted" and part.steps == 10
    assert part.history.step.tolist() == list(range(11))
    i = int(np.argmin(part.history.cost))
    assert part.best_step == i and part.cost == pytest.approx(part.history.cost[i], rel=1e-12)
    np.testing.assert_allclose(part.values, part.history.values[i], rtol=1e-14)
    rest = tu.tune(problem, "adam", max_steps=60, start=part.position, step_offset=part.steps)
    assert rest.history.step[0] == 10 and rest.history.step[-1] == 60
    assert rest.history.cost[0] == pytest.approx(part.cost, rel=1e-12)  # continues from the best so far
    assert rest.cost < part.cost
    # a callback returning True stops as well; a Vehicle is a valid start
    early = tu.tune(problem, "adam", max_steps=60, start=part.vehicle, callback=lambda info: info.step >= 3)
    assert early.stopped_by == "callback" and early.steps == 3


def test_a_baseline_on_its_bounds_starts_there_exactly():
    # c_s on both default c_bounds: exp(log 2000.0) = 1999.9999999999998 and exp(log 1e5) = 100000.00000000001
    # lie outside them, so a projection through the logarithm alone refused this baseline
    lo, hi = tu.DEFAULT_C_BOUNDS
    v = damped_n3().replace(c_s=[lo, 8000.0, hi])
    p = tu.TuningProblem(v, TERRAIN, tu.MissionProfile(SPEEDS), travel_limit=TRAVEL)
    np.testing.assert_array_equal(p.initial_values, np.concatenate([v.k_s, v.c_s]))  # the values as given, bitwise
    u = p.initial_position()
    assert np.all(np.isfinite(u)) and u[3] < -27 and u[5] > 27
    res = tu.tune(p, "adam", max_steps=0)
    np.testing.assert_array_equal(res.values[[3, 5]], [lo, hi])  # the bounds bitwise, the rest to rounding
    np.testing.assert_allclose(res.values, p.initial_values, rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(res.vehicle.c_s)[[0, 2]], [lo, hi])
    # a few rounding units past a bound is on it (snapped); further out is refused, naming the parameter
    eps = np.finfo(float).eps
    near = tu.TuningProblem(v.replace(c_s=[lo * (1 - 2 * eps), 8000.0, hi * (1 + 2 * eps)]), TERRAIN,
                            tu.MissionProfile(SPEEDS), travel_limit=TRAVEL)
    np.testing.assert_array_equal(near.initial_values[3:], [lo, 8000.0, hi])
    with pytest.raises(ValueError, match=r"c_s\[1\] = .* lies outside c_bounds"):
        tu.TuningProblem(v.replace(c_s=[lo * (1 - 1e-9), 8000.0, hi]), TERRAIN, tu.MissionProfile(SPEEDS))


def test_a_result_on_its_bounds_restarts_and_round_trips_exactly(problem, tmp_path):
    # c_s[1] far below its lower bound and c_s[3] far above its upper one in the box map: exp(log lo + span
    # sigmoid(u)) rounds one unit past each bound there, as an optimiser pressing on a bound ends
    u = problem.initial_position().copy()
    u[3], u[5] = -60.0, 60.0
    raw = np.asarray(problem.values_from_position(u))
    assert raw[3] < problem.lower[3] and raw[5] > problem.upper[5]  # the rounding this guards against
    res = tu.tune(problem, "adam", max_steps=0, start=u)
    np.testing.assert_array_equal(res.values[[3, 5]], [problem.lower[3], problem.upper[5]])
    np.testing.assert_array_equal(np.asarray(res.vehicle.c_s)[[0, 2]], [problem.lower[3], problem.upper[5]])
    assert np.all((res.values >= problem.lower) & (res.values <= problem.upper))
    path = tmp_path / "tuned.toml"
    tio.save_vehicle(path, res.vehicle)
    back = tio.load_vehicle(path)
    for field in ("k_s", "c_s"):
        np.testing.assert_array_equal(getattr(back, field), getattr(res.vehicle, field))
    for start in (res.vehicle, back, res.position):
        again = tu.tune(problem, "adam", max_steps=0, start=start)
        np.testing.assert_array_equal(again.values[[3, 5]], res.values[[3, 5]])  # on the bounds, bitwise
        np.testing.assert_allclose(again.values, res.values, rtol=1e-14)
    # the metrics are those of the design on its bounds (the core API on the file's vehicle)
    acc = tr.rms_hull_accelerations(back, TERRAIN, np.asarray(SPEEDS))
    np.testing.assert_allclose(again.metrics.bounce[0], acc.bounce, rtol=1e-10)
    assert again.constraints.at_bounds == ("c_s[1]", "c_s[3]")


BAD_PROBLEMS = [
    ("weights", lambda: tu.MissionProfile([1.0, 2.0], weights=[-1.0, 2.0])),
    ("weights", lambda: tu.MissionProfile([1.0, 2.0], weights=[0.0, 0.0])),
    ("weights", lambda: tu.MissionProfile([1.0, 2.0], weights=[1.0])),
    ("speeds", lambda: tu.MissionProfile([])),
    ("speeds", lambda: tu.MissionProfile([0.0, 4.0])),
    ("terrain_weights", lambda: tu.TuningProblem(damped_n3(), [TERRAIN, TERRAIN], terrain_weights=[1.0, -1.0])),
    ("terrain_weights", lambda: tu.TuningProblem(damped_n3(), [TERRAIN, TERRAIN], terrain_weights=[0.0, 0.0])),
    ("k_bounds", lambda: tu.TuningProblem(damped_n3(), TERRAIN, k_bounds=(5e5, 5e4))),
    ("c_bounds", lambda: tu.TuningProblem(damped_n3(), TERRAIN, c_bounds=(0.0, 1e4))),
    ("k_bounds", lambda: tu.TuningProblem(damped_n3(), TERRAIN, k_bounds=(2e5, 5e5))),  # baseline outside
    ("travel_limit", lambda: tu.TuningProblem(damped_n3(), TERRAIN, travel_limit=0.0)),
    ("travel_limit", lambda: tu.TuningProblem(damped_n3(), TERRAIN, travel_limit=[0.3, -0.1, 0.3])),
    ("load_fraction", lambda: tu.TuningProblem(damped_n3(), TERRAIN, load_fraction=-0.5)),
    ("measure", lambda: tu.TuningProblem(damped_n3(), TERRAIN, measure="comfort")),
    ("parametrisation", lambda: tu.TuningProblem(damped_n3(), TERRAIN, parametrisation="per-wheel")),
    ("groups", lambda: tu.TuningProblem(damped_n3(), TERRAIN, parametrisation="grouped")),
    ("groups", lambda: tu.TuningProblem(damped_n3(), TERRAIN, parametrisation="grouped", groups=[[0], [1]])),
    ("groups", lambda: tu.TuningProblem(damped_n3(), TERRAIN, groups=[[0, 1, 2]])),
    ("undamped_wheels", lambda: tu.TuningProblem(damped_n3(), TERRAIN, undamped_wheels=[0, 1, 2])),
    ("undamped_wheels", lambda: tu.TuningProblem(damped_n3(), TERRAIN, undamped_wheels=[7])),
    ("pitch_length", lambda: tu.TuningProblem(damped_n3(), TERRAIN, pitch_length=0.0)),
    ("penalty_weight", lambda: tu.TuningProblem(damped_n3(), TERRAIN, penalty_weight=-1.0)),
    ("constraint_margin", lambda: tu.TuningProblem(damped_n3(), TERRAIN, constraint_margin=1.5)),
]


@pytest.mark.parametrize("name, make", BAD_PROBLEMS, ids=[f"{n}-{i}" for i, (n, _) in enumerate(BAD_PROBLEMS)])
def test_invalid_problem_settings_raise(name, make):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize("kwargs, name", [
    (dict(optimizer="sgd"), "optimizer"), (dict(max_steps=-1), "max_steps"), (dict(learning_rate=0.0), "learning_rate"),
    (dict(gtol=-1.0), "gtol"), (dict(ftol=float("nan")), "ftol"), (dict(start=[0.0]), "start"),
    (dict(final_lr_fraction=0.0), "final_lr_fraction"), (dict(callback=3), "callback")])
def test_invalid_tune_settings_raise(problem, kwargs, name):
    with pytest.raises(ValueError, match=name):
        tu.tune(problem, **kwargs)


# -- command line ---------------------------------------------------------------------------------------

def _parser():
    parser = argparse.ArgumentParser(prog="trackride")
    sub = parser.add_subparsers(dest="command", required=True)
    ct.add_parser(sub)
    return parser


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def _history(path):
    from helpers import csv_lines

    rows = list(csv.reader(csv_lines(path)))
    return rows[0], np.array(rows[1:], dtype=float)


def test_cli_tune_writes_files_that_read_back(tmp_path, capsys):
    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, damped_n3(), name="three wheels")
    out = tmp_path / "run"
    rc = _run(["tune", "--vehicle", str(vfile), "--speeds", "3,8,14", "--travel-limit", str(TRAVEL),
               "--min-hull-frequency", "0", "--steps", "30", "--out", str(out), "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "cost:    baseline" in text and "tuned" in text and "constraints at the tuned design" in text
    for name in ct.FILES:
        assert (out / name).stat().st_size > 0, name
    tuned = tio.load_vehicle(out / "tuned_vehicle.toml")
    ckpt = json.loads((out / "checkpoint.json").read_text())
    np.testing.assert_allclose(tuned.k_s, ckpt["values"][:3], rtol=1e-15)
    np.testing.assert_allclose(tuned.c_s, ckpt["values"][3:], rtol=1e-15)
    np.testing.assert_array_equal(tio.load_vehicle(out / "checkpoint_vehicle.toml").k_s, tuned.k_s)
    header, hist = _history(out / "history.csv")
    assert header[:7] == ["step", "cost", "comfort", "penalty", "travel_ratio", "load_ratio", "grad_norm"]
    assert hist[:, 0].tolist() == list(range(31))
    # the file's design re-evaluated independently gives the best cost of the history
    p = tu.TuningProblem(damped_n3(), TERRAIN, tu.MissionProfile(SPEEDS), travel_limit=TRAVEL)
    assert p.evaluate(tuned).cost == pytest.approx(hist[:, 1].min(), rel=1e-10)
    assert ckpt["step"] == 30 and ckpt["best_cost"] == pytest.approx(hist[:, 1].min(), rel=1e-12)
    from helpers import csv_lines

    header, *rows = list(csv.reader(csv_lines(out / "metrics.csv")))
    metrics = np.array([r[:-1] for r in rows], dtype=float)
    assert header[3] == "speed_m_per_s" and metrics[:, 3].tolist() == list(SPEEDS)
    assert header[-1] == "terrain_model" and {r[-1] for r in rows} == {repr(TERRAIN)}


def test_cli_retunes_its_own_tuned_vehicle_with_parameters_on_their_bounds(tmp_path, capsys, monkeypatch):
    # the baseline's c_s on both default bounds: the tuned file of a run of no steps holds them, and a
    # run from that file keeps them over its steps (the cost presses on both bounds). The first run is
    # of no steps so that both runs have the baseline's structure (the compiled step of the tests
    # above); a travel limit the few steps meet (a violated one ends the command with status 3).
    import matplotlib.pyplot as plt

    monkeypatch.setattr(tio, "save_figure", lambda fig, path, dpi=120: plt.close(fig))  # PNGs: tested above
    lo, hi = tu.DEFAULT_C_BOUNDS
    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, damped_n3().replace(c_s=[lo, 8000.0, hi]))
    common = ["--speeds", "3,8,14", "--travel-limit", "0.6", "--min-hull-frequency", "0", "--quiet"]
    assert _run(["tune", "--vehicle", str(vfile), "--out", str(tmp_path / "a"), "--steps", "0", *common]) == 0
    first = tio.load_vehicle(tmp_path / "a" / "tuned_vehicle.toml")
    np.testing.assert_array_equal(np.asarray(first.c_s)[[0, 2]], [lo, hi])
    ckpt = tio.load_vehicle(tmp_path / "a" / "checkpoint_vehicle.toml")  # the same design, the same bits
    np.testing.assert_array_equal(np.asarray(ckpt.c_s), np.asarray(first.c_s))
    np.testing.assert_array_equal(json.loads((tmp_path / "a" / "checkpoint.json").read_text())["values"][3:],
                                  np.asarray(first.c_s))
    assert _run(["tune", "--vehicle", str(tmp_path / "a" / "tuned_vehicle.toml"), "--out", str(tmp_path / "b"),
                 "--steps", "3", *common]) == 0
    assert "cost:    baseline" in capsys.readouterr().out
    second = tio.load_vehicle(tmp_path / "b" / "tuned_vehicle.toml")
    np.testing.assert_array_equal(np.asarray(second.c_s)[[0, 2]], [lo, hi])
    assert np.all(np.asarray(second.k_s) != np.asarray(first.k_s))  # the steps moved the free parameters


def test_cli_tune_takes_a_registry_measure(tmp_path, capsys, monkeypatch):
    # a registry output is a measure through the same path as hull/iso/absorbed_power: the full set
    # of files, the column and the summary in the registry's unit, the values those of the public
    # metric function (rms bounce at the C.G.)
    import matplotlib.pyplot as plt
    from helpers import csv_lines

    monkeypatch.setattr(tio, "save_figure", lambda fig, path, dpi=120: (plt.close(fig),
                                                                         tio.atomic_write_bytes(path, b"png")))
    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, damped_n3())
    out = tmp_path / "run"
    assert _run(["tune", "--vehicle", str(vfile), "--measure", "bounce", "--speeds", "3,8,14",
                 "--min-hull-frequency", "0", "--steps", "0", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == sorted(ct.FILES)
    expected = np.asarray(tr.rms_hull_accelerations(damped_n3(), TERRAIN, np.asarray(SPEEDS)).bounce)
    header, *rows = list(csv.reader(csv_lines(out / "metrics.csv")))
    assert "baseline_bounce_m_per_s2" in header and "tuned_bounce_m_per_s2" in header
    np.testing.assert_allclose([float(r[header.index("baseline_bounce_m_per_s2")]) for r in rows], expected,
                               rtol=1e-10)
    line = next(ln for ln in text.splitlines() if ln.startswith("mission "))
    assert line.startswith("mission rms hull bounce acceleration at the C.G.: baseline ")
    assert line.count(" m/s^2 ") == 2
    mission = np.sqrt(np.mean(expected**2))  # uniform time shares
    assert float(line.split("baseline ")[1].split()[0]) == pytest.approx(mission, rel=1e-5)  # printed to 6 digits
    assert line + "\n" in (out / "summary.txt").read_text()


@pytest.mark.parametrize("measure, column, words", [
    ("pitch", "pitch_rad_per_s2", "rms hull pitch acceleration [rad/s^2]"),
    ("deflection", "deflection_m", "rms suspension deflection (root mean square over the wheels) [m]"),
    ("max_wheel_load_ratio", "max_wheel_load_ratio_ratio", "largest rms dynamic / static wheel load over the "
                                                            "wheels [1]"),
    ("hull", "hull_m_per_s2", "rms hull acceleration sqrt(bounce^2 + (r pitch)^2) [m/s^2]"),
    ("absorbed_power", "absorbed_power_W", "absorbed power [W]"),
])
def test_registry_measures_are_named_in_their_registry_words_and_unit(measure, column, words):
    # the words, the unit and the metrics.csv column of every measure from one place (the registry
    # for its outputs), the old names of hull/iso/absorbed_power kept; no compiled problem needed
    from types import SimpleNamespace

    from trackride_jax.plotting._tuning import _measure_label

    assert f"{tu.measure_description(measure)} [{tu.measure_unit(measure)}]" == words
    problem = SimpleNamespace(measure=measure, terrains=[TERRAIN], mission=tu.MissionProfile([3.0]))
    m = SimpleNamespace(comfort=np.ones((1, 1)), bounce=np.ones((1, 1)), pitch=np.ones((1, 1)),
                        deflection=np.ones((1, 1, 3)), load_ratio=np.ones((1, 1, 3)))
    header, _ = ct._metrics_rows(problem, SimpleNamespace(baseline_metrics=m, metrics=m))
    assert header[5:7] == [f"baseline_{column}", f"tuned_{column}"]
    if measure not in tu.MEASURES:
        assert _measure_label(measure).startswith(tr.OUTPUTS[measure].label)
    assert "2 stations" in tu.measure_description("wk_vertical", n_stations=2)


def test_cli_tune_failure_in_the_middle_of_its_files_leaves_the_previous_set(tmp_path, capsys, monkeypatch):
    # a write that fails after some files of the set are written (a full disk at the first figure)
    # leaves every file of the previous run as it was and no temporary; the problem of
    # test_cli_retunes_its_own_tuned_vehicle_with_parameters_on_their_bounds (its compiled step)
    import errno

    import matplotlib.pyplot as plt

    def fake_png(fig, path, dpi=120):
        plt.close(fig)
        tio.atomic_write_bytes(path, b"png")

    monkeypatch.setattr(tio, "save_figure", fake_png)
    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, damped_n3())
    out = tmp_path / "run"
    argv = ["tune", "--vehicle", str(vfile), "--speeds", "3,8,14", "--travel-limit", "0.6", "--min-hull-frequency",
            "0", "--steps", "0", "--out", str(out), "--quiet"]
    assert _run(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == sorted(ct.FILES)

    def full_disk(fig, path, dpi=120):
        plt.close(fig)
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tio, "save_figure", full_disk)
    with pytest.raises(OSError, match="No space left"):
        _run(argv + ["--k-s", "90000", "--overwrite"])  # another design: other files
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    capsys.readouterr()


def test_cli_interrupt_writes_checkpoint_and_resume_continues(tmp_path, monkeypatch, capsys):
    vfile = tmp_path / "three.toml"
    tio.save_vehicle(vfile, damped_n3())
    out = tmp_path / "run"
    # the same problem as test_cli_tune_writes_files_that_read_back (no hull-mode limit): one compiled step
    argv = ["tune", "--vehicle", str(vfile), "--speeds", "3,8,14", "--travel-limit", str(TRAVEL), "--steps", "30",
            "--min-hull-frequency", "0", "--out", str(out)]

    def interrupt(self, info):
        if info.step == 12:
            raise KeyboardInterrupt  # what Ctrl-C does during the run

    with monkeypatch.context() as m:
        m.setattr(ct.Progress, "update", interrupt)
        assert _run(argv) == ct.EXIT_INTERRUPTED
    assert "interrupted at step 12" in capsys.readouterr().out
    ckpt = json.loads((out / "checkpoint.json").read_text())
    assert ckpt["step"] == 12
    _, hist = _history(out / "history.csv")
    assert hist[:, 0].tolist() == list(range(13))
    assert ckpt["best_cost"] == pytest.approx(hist[:, 1].min(), rel=1e-12)
    best = tio.load_vehicle(out / "checkpoint_vehicle.toml")
    np.testing.assert_allclose(best.k_s, ckpt["values"][:3], rtol=1e-15)

    assert _run(argv + ["--resume"]) == 0
    assert "resuming from" in capsys.readouterr().out
    _, hist = _history(out / "history.csv")
    assert hist[:, 0].tolist() == list(range(31))  # steps 0-11 kept, 12-30 continued
    assert hist[12, 1] == pytest.approx(ckpt["best_cost"], rel=1e-12)  # restarted from the best so far
    final = json.loads((out / "checkpoint.json").read_text())
    assert final["step"] == 30 and final["best_cost"] <= ckpt["best_cost"]
    # a resume with other settings is refused, naming them
    with pytest.raises(ValueError, match="travel_limit"):
        _run(argv[:-4] + ["--travel-limit", "0.4", "--steps", "30", "--out", str(out), "--resume"])


def test_cli_rejects_bad_options(tmp_path):
    with pytest.raises(ValueError, match="measure"):
        _run(["tune", "--measure", "nope", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="--resume"):
        _run(["tune", "--speeds", "3,8", "--out", str(tmp_path / "empty"), "--resume", "--quiet"])
    assert ct.main(["--optimizer", "nope", "--speeds", "3", "--out", str(tmp_path / "y"), "--quiet"]) == 2


def test_cli_tune_takes_terrain_files_and_baseline_overrides(tmp_path):
    iso = tmp_path / "iso.toml"
    iso.write_text('model = "iso8608"\nclass = "D"\nwaviness = 2.5\nband = [0.05, 3.0]\n')
    first = tmp_path / "first.toml"
    tr.save_terrain(first, tr.Terrain(0.004, 0.9))
    args = _parser().parse_args(["tune", "--terrain", str(iso), "--terrain", str(first), "--k-s", "90000",
                                 "--speeds", "3,8", "--out", str(tmp_path / "o")])
    problem = ct.problem_from_args(args)
    assert [type(t).__name__ for t in problem.terrains] == ["ISO8608Terrain", "Terrain"]
    np.testing.assert_array_equal(np.asarray(problem.terrains[0].exponential_components()[0]),
                                  np.asarray(tr.ISO8608Terrain("D", 2.5, band=(0.05, 3.0)).exponential_components()[0]))
    np.testing.assert_array_equal(np.asarray(problem.vehicle.k_s), 90000.0)
    # the metrics table writes each terrain model, first-order parameters where they exist
    header, rows = ct._metrics_rows(problem, _FakeResult(problem))
    assert header[-1] == "terrain_model" and rows[0][-1].startswith("ISO8608Terrain(")
    assert np.isnan(rows[0][1]) and rows[-1][1:3] == [0.004, 0.9]


class _FakeResult:
    """The baseline metrics twice: what _metrics_rows reads from a TuningResult."""

    def __init__(self, problem):
        self.baseline_metrics = self.metrics = problem.baseline_metrics


def test_default_optimiser_converges_to_scipy_lbfgsb_on_a_constrained_two_terrain_problem():
    """5 wheels, two terrains, active travel and wheel-load constraints, one k_s on its bound:
    the default stops on its stationarity test within 0.1 % (here 1e-9) of scipy's L-BFGS-B
    optimum from the same start, its result inside the bounds exactly and restartable."""
    v = tr.Vehicle(hull_mass=15000.0, hull_pitch_inertia=40000.0, wheel_mass=300.0,
                   wheel_x=[-2.0, -1.0, 0.0, 1.0, 2.0], k_s=1.2e5, c_s=1.5e4, k_w=8e5, k_tt=3e4)
    p = tu.TuningProblem(v, [tr.Terrain(0.001, 1.0), tr.Terrain(0.002, 0.5)],
                         tu.MissionProfile(np.array([3.0, 6.0, 10.0, 15.0])), measure="hull",
                         travel_limit=0.12, load_fraction=0.55)

    def fun(log_values):
        value, grad = p.objective_log_and_grad(log_values)
        return float(value), np.asarray(grad, dtype=float)

    ref = minimize(fun, np.log(p.initial_values), jac=True, method="L-BFGS-B",
                   bounds=list(zip(np.log(p.lower), np.log(p.upper))), options=dict(ftol=1e-15, gtol=1e-12,
                                                                                    maxiter=2000))
    res = tu.tune(p)
    assert res.optimizer == "lbfgs" and res.converged and res.stopped_by in ("gtol", "ftol")
    assert res.cost <= ref.fun * (1 + 1e-3)
    assert res.cost == pytest.approx(ref.fun, rel=1e-9)
    assert np.all((res.values >= p.lower) & (res.values <= p.upper))
    assert np.any(np.isclose(res.values, p.lower, rtol=1e-9))  # the optimum holds k_s[1] on its bound
    again = tu.tune(p, start=res.vehicle, max_steps=5)  # a result on a bound restarts from it
    assert again.cost == pytest.approx(res.cost, rel=1e-9)


def test_tune_takes_the_full_step_from_where_the_modal_form_refuses(monkeypatch):
    """``tune`` compiles its step with the modal form alone (half the compile time of the cond with
    the Bartels-Stewart fallback) and, once a modal evaluation in a step is refused, reruns that
    step with the full one and keeps it: the run is then the full step's, bit for bit."""
    from trackride_jax.analysis.tuning import _cost

    # four identical wheels, no track tension: two wheel-hop modes repeat for every such design
    v = tr.Vehicle(hull_mass=12000.0, hull_pitch_inertia=30000.0, wheel_mass=300.0, wheel_x=[-1.5, -0.5, 0.5, 1.5],
                   k_s=1.0e5, c_s=1.2e4, k_w=6.0e5, k_tt=0.0)
    with pytest.raises(tr.ModalIllConditionedError):
        tr.rms_hull_accelerations(v, TERRAIN, 8.0, solver="modal")
    p = tu.TuningProblem(v, TERRAIN, tu.MissionProfile([4.0, 10.0]))
    assert _cost.optimistic_static(p.static, p.vehicle, p.data["stations"]) is not None
    # the baseline's metrics (eager, modal first) are the full evaluation's: the modal form refused it
    data = {k: x for k, x in p.data.items() if k not in _cost._PARAMETER_KEYS}
    assert p.baseline_metrics.cost == float(_cost._evaluate_jit(p.static, data, p.vehicle)["cost"])
    # an outside optimiser's value and gradient (modal form first, eagerly) are the full choice's too
    log_values = np.log(p.initial_values)
    value, grad = p.objective_log_and_grad(log_values)
    full = _cost._objective_log_and_grad(p.static, p.data, jnp.asarray(log_values))
    assert np.isfinite(float(value)) and float(value) == float(full[0])
    np.testing.assert_array_equal(np.asarray(grad), np.asarray(full[1]))
    res = tu.tune(p, "adam", max_steps=4)
    assert res.stopped_by == "max_steps" and np.all(np.isfinite(res.history.cost))  # the first step rerun
    # an evaluation reports a refusal in its outputs (its value NaN); an L-BFGS step ORs in its line-search
    # trials' (test_lbfgs_step_reports_a_refusal_in_any_line_search_trial)
    fast = _cost.optimistic_static(p.static, p.vehicle, p.data["stations"])
    u = jnp.asarray(p.initial_position())
    cost, parts = _cost._objective_jit(fast, p.data, u)
    assert bool(parts.refused) and not np.isfinite(float(cost))
    monkeypatch.setattr(p, "_fast_static", None)  # the full step throughout
    ref = tu.tune(p, "adam", max_steps=4)
    np.testing.assert_array_equal(res.history.cost, ref.history.cost)
    np.testing.assert_array_equal(res.history.values, ref.history.values)


def test_constraint_lines_number_wheels_and_terrains_from_one():
    # what a person reads counts from 1: the leading wheel is wheel 1, the first terrain terrain 1
    item = tr.ConstraintStatus("travel", 0, 0.2, 0.25, 0.2, True, 8.0, 0)
    line, = tr.ConstraintReport((item,), True, ()).lines()
    assert "wheel 1:" in line and "terrain 1)" in line and "terrain 0" not in line


def test_the_tuning_evaluation_has_no_host_callback(problem):
    """JAX keeps no program with a host callback in its persistent compilation cache, so a repeated
    ``trackride tune`` would compile its cost again: the value-and-gradient program of the
    modal-only structure (the default's on the CPU; the full one never had a callback), the one
    program of the cost a run compiles, lowers to a pure program."""
    from trackride_jax.analysis.tuning import _optimiser

    assert problem._fast_static is not None
    u = jnp.asarray(problem.initial_position())
    text = _optimiser._evaluate_position.lower(problem._fast_static, problem.data, u).as_text()
    assert "callback" not in text


class _TrialParts(NamedTuple):
    cost: float
    refused: bool


def test_lbfgs_line_search_trial_refused_by_the_modal_form_is_evaluated_again_in_full(monkeypatch):
    """A line-search trial the modal-only structure refuses is evaluated again with the full
    choice, which serves every later evaluation; the L-BFGS moves reach the quadratic's minimum
    (its closed form) with every accepted point's value and gradient the full structure's."""
    from types import SimpleNamespace

    from trackride_jax.analysis.tuning import _optimiser

    target, calls = np.array([3.0, 1.0]), []

    def fake_evaluate(structure, data, x):  # a quadratic; under "fast", designs with x[0] > 2.5 are refused
        x = np.asarray(x)
        calls.append((structure, x.copy()))
        refused = structure == "fast" and x[0] > 2.5
        cost = np.nan if refused else float(np.sum((x - target) ** 2 * [1.0, 10.0]))
        grad = 2 * (x - target) * [1.0, 10.0]
        return _TrialParts(cost, refused), grad, np.linalg.norm(grad), x

    monkeypatch.setattr(_optimiser, "_evaluate_position", fake_evaluate)
    evaluate = _optimiser._Evaluator(SimpleNamespace(static="full", _fast_static="fast", data=None))
    optimizer = _optimiser._make_optimizer("lbfgs", None, 10)
    u = np.zeros(2)
    at_u, state = evaluate(u), _optimiser._strong(optimizer.init(jnp.asarray(u)))
    assert evaluate.fast == "fast"  # the start is not refused
    for _ in range(20):
        if at_u.grad_norm < 1e-10:
            break
        updates, state = _optimiser._transform("lbfgs", 10, None, jnp.asarray(at_u.grad), state, jnp.asarray(u))
        u, at_u, state = _optimiser._lbfgs_move(evaluate, optimizer, 10, None, u, at_u, np.asarray(updates), state)
    np.testing.assert_allclose(u, target, atol=1e-9)
    first_full = next(i for i, (s, _) in enumerate(calls) if s == "full")
    assert calls[first_full - 1][0] == "fast" and calls[first_full - 1][1][0] > 2.5  # a refused trial...
    np.testing.assert_array_equal(calls[first_full][1], calls[first_full - 1][1])  # ...evaluated again in full
    assert all(s == "full" for s, _ in calls[first_full:]) and evaluate.fast is None
    assert all(not (s == "fast" and x[0] > 2.5) for s, x in calls[:first_full - 1])
