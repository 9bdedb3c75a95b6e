"""Acausal component models (tests/modelica/Connectors): connect() of pins and flanges with
flow variables, built with ``build_class`` and run in Co-Simulation and Model Exchange
against the exact solutions of their linear ODEs; a linear algebraic loop through a
resistor bridge; the refusals (stream connectors, a high-index rigid coupling)."""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.linalg import expm

from ip3d.fmus.build import BuildError, build_class
from ip3d.fmus.frontend import ModelicaError

CONNECTORS = Path(__file__).parent / "modelica" / "Connectors"
BOTH = ["CoSimulation", "ModelExchange"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("connectors")

    @functools.cache  # each model built once per module
    def fmu(name: str) -> Path:
        return build_class(f"Connectors.{name}", CONNECTORS, out).path

    return fmu


def linear_response(A, b, x0, t):
    """x(t) of x' = A x + b from x0 (exact, by the augmented matrix exponential)."""
    n = len(x0)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, b
    return np.array([(expm(M * ti) @ np.append(x0, 1.0))[:n] for ti in t])


@pytest.mark.parametrize("fmi_type", BOTH)
def test_rc_through_a_resistor_bridge(built, fmi_type):
    # the bridge (r1..r5) seen from the capacitor is a Thevenin source: solve its nodal equations
    G = np.array([[1 + 1 / 3 + 1 / 5, -1 / 5], [-1 / 5, 1 / 2 + 1 / 4 + 1 / 5]])  # nodes a (r1.n), b (r2.n)
    # node c (capacitor) at voltage vc: currents in from source (3 V) and out to c
    # open circuit: vc free, no current into the capacitor -> solve the 3-node system
    def node_voltages(vc):
        rhs = np.array([3 / 1 + vc / 3, 3 / 2 + vc / 4])
        return np.linalg.solve(G, rhs)
    def current_into_c(vc):
        va, vb = node_voltages(vc)
        return (va - vc) / 3 + (vb - vc) / 4
    i0, i1 = current_into_c(0.0), current_into_c(1.0)
    v_th, r_th = -i0 / (i1 - i0), -1 / (i1 - i0)
    result = simulate_fmu(str(built("RCBridge")), fmi_type=fmi_type, stop_time=2, output_interval=0.05,
                          relative_tolerance=1e-10, output=["cap.v", "r5.i"])
    exact = v_th * (1 - np.exp(-result["time"] / (r_th * 0.1)))
    assert np.max(np.abs(result["cap.v"] - exact)) < 1e-5
    va, vb = node_voltages(result["cap.v"][-1])
    assert result["r5.i"][-1] == pytest.approx((va - vb) / 5, abs=1e-5)


@pytest.mark.parametrize("fmi_type", BOTH)
def test_mass_spring_damper_on_flanges(built, fmi_type):
    m, c, d = 0.5, 4.0, 0.6
    result = simulate_fmu(str(built("MassSpringDamper")), fmi_type=fmi_type, stop_time=5, output_interval=0.05,
                          relative_tolerance=1e-10, output=["mass.s", "mass.v", "spring.f", "damper.f"])
    exact = linear_response(np.array([[0, 1], [-c / m, -d / m]]), np.zeros(2), np.array([1.0, 0.0]), result["time"])
    assert np.max(np.abs(result["mass.s"] - exact[:, 0])) < 1e-5
    assert np.max(np.abs(result["mass.v"] - exact[:, 1])) < 1e-5
    # the flow sums: the spring pulls the mass with c s, the damper with d v
    assert np.max(np.abs(result["spring.f"] - c * exact[:, 0])) < 1e-4
    assert np.max(np.abs(result["damper.f"] + d * exact[:, 1])) < 1e-4


@pytest.mark.parametrize("fmi_type", BOTH)
def test_dc_motor(built, fmi_type):
    V, R, L, k, J, d = 12.0, 0.5, 0.01, 0.05, 2e-4, 1e-4
    result = simulate_fmu(str(built("DCMotor")), fmi_type=fmi_type, stop_time=0.5, output_interval=0.005,
                          relative_tolerance=1e-10, output=["inductance.i", "rotor.w", "emf.v"])
    A = np.array([[-R / L, -k / L], [k / J, -d / J]])
    exact = linear_response(A, np.array([V / L, 0.0]), np.zeros(2), result["time"])
    assert np.max(np.abs(result["rotor.w"] - exact[:, 1])) < 1e-4 * np.max(np.abs(exact[:, 1]))
    assert np.max(np.abs(result["inductance.i"] - exact[:, 0])) < 1e-4 * np.max(np.abs(exact[:, 0]))
    assert result["rotor.w"][-1] == pytest.approx(k * V / (R * d + k * k), rel=1e-3)  # its steady speed
    assert np.max(np.abs(result["emf.v"] - k * result["rotor.w"])) < 1e-9


def test_a_stream_connector_is_refused_with_its_line(tmp_path):
    with pytest.raises(ModelicaError) as error:
        build_class("Connectors.StreamPort", CONNECTORS, tmp_path)
    assert "stream variables are not supported (port.h_outflow" in error.value.message
    assert error.value.locations[0].file.name == "package.mo"
    line = (CONNECTORS / "package.mo").read_text().splitlines()[error.value.locations[0].line - 1]
    assert "stream Real h_outflow" in line


@pytest.mark.parametrize("fmi_type", BOTH)
def test_rigidly_coupled_inertias_share_one_state(built, fmi_type):
    result = simulate_fmu(str(built("RigidInertias")), fmi_type=fmi_type, stop_time=1, output_interval=0.05,
                          relative_tolerance=1e-10, output=["a.phi", "b.phi", "b.w", "a.flange_b.tau"])
    t = result["time"]
    alpha = 3.0 / (1.0 + 2.0)
    assert np.max(np.abs(result["a.phi"] - alpha * t ** 2 / 2)) < 1e-8
    assert np.max(np.abs(result["b.phi"] - result["a.phi"])) < 1e-12
    assert np.max(np.abs(result["b.w"] - alpha * t)) < 1e-8
    assert np.max(np.abs(result["a.flange_b.tau"] + 2.0 * alpha)) < 1e-8  # b's inertia pulls back on a


def test_a_state_held_by_the_equations_with_another_fixed_start_is_refused(tmp_path):
    with pytest.raises(ModelicaError) as error:
        build_class("Connectors.HeldMass", CONNECTORS, tmp_path)
    assert "mass.s has fixed = true (start 1.0) but the equations hold it at 0.0" in error.value.message
    assert "over-determined" in error.value.message
