"""Suspension preload in the static equilibrium (against numpy on a hand-built stiffness matrix and
against statics), the tuning constraint reading it, and the plausibility warnings for unit slips
(library, CLI and the profile fit)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import vehicle_n3

import trackride_jax as tr
from trackride_jax.cli import main

G = 9.80665
PRELOAD = np.array([3000.0, 500.0, 2000.0])  # N, not proportional to k_s: the preload moves load between wheels


def numpy_statics(v, preload):
    """q = [y_h, theta_h, y_1..y_N] of K q = -W + T^T P, K assembled here from the equations of motion
    (hull on N springs at x_i, wheels on k_w and the k_tt chain), solved with numpy."""
    x = np.asarray(v.wheel_x, dtype=float)
    n = x.size
    k_s, k_w, k_tt = (np.broadcast_to(np.asarray(getattr(v, f), dtype=float), (n,)) for f in ("k_s", "k_w", "k_tt"))
    k = np.zeros((n + 2, n + 2))
    for i in range(n):
        # spring i: deflection d_i = y_h + x_i theta - y_i, potential k_s d^2 / 2
        row = np.zeros(n + 2)
        row[0], row[1], row[2 + i] = 1.0, x[i], -1.0
        k += k_s[i] * np.outer(row, row)
        k[2 + i, 2 + i] += k_w[i]
    for i in range(n - 1):  # track-tension spring between wheels i and i + 1
        k[2 + i, 2 + i] += k_tt[i]
        k[3 + i, 3 + i] += k_tt[i]
        k[2 + i, 3 + i] -= k_tt[i]
        k[3 + i, 2 + i] -= k_tt[i]
    weight = np.r_[float(v.hull_mass) * G, 0.0, np.broadcast_to(np.asarray(v.wheel_mass, dtype=float), (n,)) * G]
    # the preload pushes the hull up at x_i (force P_i, moment x_i P_i) and wheel i down
    force = -weight + np.r_[np.sum(preload), np.sum(x * preload), -preload]
    return np.linalg.solve(k, force)


def test_static_equilibrium_with_preload_against_numpy_and_statics():
    v = vehicle_n3()
    st = tr.static_equilibrium(v.replace(preload=PRELOAD))
    q = numpy_statics(v, PRELOAD)
    x = np.asarray(v.wheel_x)
    assert float(st.hull_sag) == pytest.approx(-q[0], rel=1e-12)
    assert float(st.pitch_trim) == pytest.approx(q[1], rel=1e-12)
    s = -(q[0] + x * q[1] - q[2:])  # compression from the rebound stop
    np.testing.assert_allclose(np.asarray(st.suspension_compression), s, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.suspension_force), PRELOAD + np.asarray(v.k_s) * s, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.wheel_loads), -np.asarray(v.k_w) * q[2:], rtol=1e-12)
    # statics: the springs (preload included) carry the hull, force and moment about the C.G.
    force = np.asarray(st.suspension_force)
    assert np.sum(force) == pytest.approx(float(v.hull_mass) * G, rel=1e-12)
    assert np.sum(x * force) == pytest.approx(0.0, abs=1e-9 * float(v.hull_mass) * G)
    assert np.sum(st.wheel_loads) == pytest.approx((float(v.hull_mass) + float(np.sum(v.wheel_mass))) * G, rel=1e-12)
    # the preload lifts the hull: less sag than the unloaded springs give
    assert float(st.hull_sag) < float(tr.static_equilibrium(v).hull_sag)
    # no preload (None) and a zero preload are the same equilibrium
    for a, b in zip(tr.static_equilibrium(v), tr.static_equilibrium(v.replace(preload=0.0))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_two_wheels_preload_only_shifts_the_static_position():
    # a hull on two springs is statically determinate: the spring forces F follow from force and moment
    # balance alone, so each wheel sits (F_i - P_i) / k_s,i above its rebound stop, whatever k_w
    v = tr.Vehicle(hull_mass=5000.0, hull_pitch_inertia=9000.0, wheel_mass=[200.0, 250.0], wheel_x=[-1.2, 1.8],
                   k_s=[80000.0, 60000.0], c_s=5000.0, k_w=[500000.0, 700000.0], k_tt=0.0, preload=[9000.0, 4000.0])
    x = np.array([-1.2, 1.8])
    f = np.linalg.solve(np.array([[1.0, 1.0], x]), np.array([5000.0 * G, 0.0]))
    st = tr.static_equilibrium(v)
    np.testing.assert_allclose(np.asarray(st.suspension_force), f, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.suspension_compression), (f - [9000.0, 4000.0]) / [80000.0, 60000.0],
                               rtol=1e-12)


def test_preload_is_jit_grad_and_stack_safe(tmp_path):
    v = vehicle_n3().replace(preload=PRELOAD)

    def sag(p):
        return tr.static_equilibrium(v.replace(preload=p)).hull_sag

    assert float(jax.jit(sag)(jnp.asarray(PRELOAD))) == pytest.approx(float(sag(PRELOAD)), rel=1e-14)
    grad = np.asarray(jax.grad(sag)(jnp.asarray(PRELOAD)))
    h = 1.0
    fd = [(float(sag(PRELOAD + h * e)) - float(sag(PRELOAD - h * e))) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(grad, fd, rtol=1e-7)  # linear in P: differences exact to rounding
    # a stack of a preloaded and a plain design: the plain one gets 0 N; vmap over the stack
    stack = tr.stack_vehicles([v, vehicle_n3()])
    np.testing.assert_array_equal(np.asarray(stack.preload), [PRELOAD, np.zeros(3)])
    sags = jax.vmap(lambda d: tr.static_equilibrium(d).hull_sag)(stack)
    np.testing.assert_allclose(np.asarray(sags), [float(sag(PRELOAD)), float(tr.static_equilibrium(vehicle_n3()).hull_sag)],
                               rtol=1e-12)
    back = tr.unstack_vehicles(stack)
    np.testing.assert_array_equal(np.asarray(back[0].preload), PRELOAD)
    # vehicle files: written when set, optional when read; bad values are refused naming the field
    path = tmp_path / "v.toml"
    tr.io.save_vehicle(path, v)
    np.testing.assert_array_equal(np.asarray(tr.load_vehicle(path).preload), PRELOAD)
    tr.io.save_vehicle(path, vehicle_n3())
    assert "preload" not in path.read_text() and tr.load_vehicle(path).preload is None
    with pytest.raises(tr.InvalidParameterError, match="preload must be non-negative"):
        vehicle_n3().replace(preload=-1.0)


def test_tuning_constraint_reads_the_vehicles_preload_as_static_equilibrium_does():
    # the settings of test_static_modal's static-constraint test: the same compiled cost
    v = vehicle_n3().replace(preload=PRELOAD)
    speeds, terrain = np.array([4.0, 12.0]), tr.Terrain(0.004, 1.5)
    p = tr.TuningProblem(v, terrain, tr.MissionProfile(speeds), total_travel=0.35, max_hull_sag=0.05,
                         max_pitch_trim=0.01)
    st = tr.static_equilibrium(v)
    s = np.asarray(st.suspension_compression)
    items = {(it.kind, it.wheel): it for it in p.constraint_report(p.baseline_metrics).items}
    for i in range(3):
        assert items[("rebound", i)].limit == pytest.approx(s[i], rel=1e-12)
    assert items[("hull_sag", -1)].value == pytest.approx(float(st.hull_sag), rel=1e-12)
    # the keyword gives the same problem as the field, and overrides it
    by_keyword = tr.TuningProblem(vehicle_n3(), terrain, tr.MissionProfile(speeds), total_travel=0.35, preload=PRELOAD,
                                  max_hull_sag=0.05, max_pitch_trim=0.01)
    np.testing.assert_array_equal(by_keyword.baseline_metrics.static_position, p.baseline_metrics.static_position)
    np.testing.assert_array_equal(np.asarray(by_keyword.vehicle.preload), PRELOAD)


def test_plausibility_warnings_flag_unit_slips_and_pass_the_paper_vehicle():
    paper = tr.paper_vehicle()
    assert tr.plausibility_warnings(paper, "cg") == []
    assert tr.plausibility_warnings(tr.paper_vehicle(k_s=85675.0)) == []  # the paper's soft variant, 0.56 m sag
    slip = tr.plausibility_warnings(tr.paper_vehicle(k_s=115.0))  # kN/m typed for N/m
    assert any("natural frequency" in w and "hull bounce" in w for w in slip)
    assert any("static deflection" in w for w in slip)
    assert all("\n" not in w for w in slip)
    # a tyre stiffness 1000 x too high puts the wheel-hop modes above 30 Hz
    stiff = tr.plausibility_warnings(paper.replace(k_w=918e6))
    assert any("natural frequency" in w and "wheel hop" in w for w in stiff)
    # stations: the wheelbase -1.727..3.29 m widened by a quarter of it (1.254 m) each side
    margin = 0.25 * (3.29 + 1.727)
    assert tr.plausibility_warnings(paper, [-1.727 - 0.99 * margin, 3.29 + 0.99 * margin, "trailing_wheel"]) == []
    far = tr.plausibility_warnings(paper, [10.0, -1.727 - 1.01 * margin])
    assert len(far) == 2 and all("station outside" in w for w in far)
    # travel: the paper vehicle's springs compress ~0.4 m at rest, beyond a 0.3 m total travel
    assert any("bump stop" in w for w in tr.plausibility_warnings(paper, total_travel=0.3))
    # a preload above a wheel's share of the weight: the wheel would float above its stop
    assert any("preload above the static load" in w for w in tr.plausibility_warnings(paper.replace(preload=60000.0)))
    # the ride response carries them with its other warnings
    res = tr.ride_response(paper, tr.Terrain(0.01, 1.5), [4.0, 12.0], station=10.0)  # test_ride_response's shapes
    assert any("station outside" in w for w in res.warnings)


def test_cli_prints_plausibility_warnings_on_stderr_and_succeeds(capsys):
    assert main(["modes", "--k-s", "115"]) == 0
    cap = capsys.readouterr()
    lines = [line for line in cap.err.splitlines() if line.startswith("warning: ")]
    assert any("natural frequency" in line for line in lines) and any("static deflection" in line for line in lines)
    assert "warning" not in cap.out.replace("# warning: lightly", "")
    assert main(["modes"]) == 0
    assert "warning:" not in capsys.readouterr().err  # the paper vehicle is plausible


def test_header_units_and_the_class_above_h(tmp_path, capsys):
    from trackride_jax.cli._terrain import header_unit, header_warnings

    assert [header_unit(c) for c in ("elevation_mm", "elevation [mm]", "height (in)", "distance_km", "distance",
                                     "elev_inches")] == ["mm", "mm", "in", "km", None, "in"]
    assert header_warnings(["distance_m", "elevation_mm"], "m", "mm") == []
    (dist, elev), = [header_warnings(["distance_km", "elevation_mm"], "m", "m")]
    assert "--elevation-unit mm" in elev and "km" in dist
    # an elevation in mm read as m: G(n0) 1e6 times too large, above class H
    rng = np.random.default_rng(0)
    s = np.arange(4096) * 0.05
    h = np.cumsum(rng.normal(0.0, 1e-3, s.size))  # a random walk, ~1e-5 m^3 at n0: class A/B in m
    fit_m = tr.fit_profile(s, h)
    assert fit_m.warnings == ()
    fit_mm = tr.fit_profile(s, 1e3 * h)
    assert fit_mm.gd_n0 == pytest.approx(1e6 * fit_m.gd_n0, rel=1e-9)
    assert fit_mm.gd_n0 > 2 * tr.ISO_CLASSES["H"] and len(fit_mm.warnings) == 1 and "class H" in fit_mm.warnings[0]
    path = tmp_path / "course.csv"
    np.savetxt(path, np.c_[s, 1e3 * h], delimiter=",", header="distance_m,elevation_mm", comments="")
    assert main(["terrain", "fit", str(path), "--out", str(tmp_path / "o")]) == 0
    captured = capsys.readouterr()
    err = captured.err
    assert "warning: the profile's elevation column 'elevation_mm' names the unit mm" in err
    assert "above ISO 8608 class H" in err and "--elevation-unit" in err
    # the summary line agrees with the warning: not "class H" for a fit a million times rougher
    assert "m^3 (above ISO 8608 class H)" in captured.out and "(ISO 8608 class H)" not in captured.out


def test_a_travel_limit_in_mm_is_flagged(capsys):
    # --travel-limit 300 (mm typed for m) can never bind: one warning line naming the option, no error
    from argparse import Namespace

    from trackride_jax.cli._common import warn_implausible

    warn_implausible(Namespace(station="cg", travel_limit=300.0, total_travel=None), tr.paper_vehicle())
    err = capsys.readouterr().err
    assert "warning: --travel-limit 300 m is more than 1 m of wheel travel" in err and err.count("\n") == 1
    warn_implausible(Namespace(station="cg", travel_limit=0.3, total_travel=None), tr.paper_vehicle())
    assert capsys.readouterr().err == ""
