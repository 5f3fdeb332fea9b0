"""Shared vehicles, terrains and solver lists for the tests."""

import numpy as np

import trackride_jax as tr

SOLVERS = ["kronecker", "bartels-stewart", "modal"]


def vehicle_n2():
    return tr.Vehicle(hull_mass=1800.0, hull_pitch_inertia=2500.0, wheel_mass=[120.0, 150.0],
                      wheel_x=[-1.2, 1.4], k_s=[60000.0, 75000.0], c_s=[4000.0, 3000.0],
                      k_w=[400000.0, 450000.0], k_tt=20000.0)


def vehicle_n3():
    return tr.Vehicle(hull_mass=9000.0, hull_pitch_inertia=30000.0, wheel_mass=[300.0, 250.0, 320.0],
                      wheel_x=[-1.5, 0.2, 1.9], k_s=[90000.0, 70000.0, 110000.0],
                      c_s=[12000.0, 0.0, 9000.0], k_w=600000.0, k_tt=40000.0)


def vehicle_n7():
    """The paper vehicle with per-wheel k_s and c_s that differ."""
    k_s = np.linspace(85675.0, 145675.0, 7)
    c_s = np.array([22520.0, 18000.0, 15000.0, 0.0, 15000.0, 20000.0, 26000.0])
    return tr.paper_vehicle(k_s=k_s, c_s=c_s)


VEHICLES = {"n2": vehicle_n2, "n3": vehicle_n3, "n7": vehicle_n7, "paper": tr.paper_vehicle}


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / np.max(np.abs(b))
