"""Controller design from the model (paper sections 4-6)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ip3d.cosim.design.controllers import DesignError, design, design_from_fmu, load_weights
from tests.conftest import ROOT
from tests.test_linearization import paper_matrices


@pytest.fixture(scope="module")
def result(fmu_paths):
    return design_from_fmu(fmu_paths["Rig"])


@pytest.mark.paper
def test_design_model_is_the_analytic_one(result):
    A_ref, B_ref = paper_matrices()
    np.testing.assert_allclose(result.A, A_ref, atol=1e-9)
    np.testing.assert_allclose(result.B, B_ref, atol=1e-9)


def test_lqr_stabilizes_and_observer_is_faster(result):
    controller = result.poles["controller"]
    observer = result.poles["observer"]
    assert controller.real.max() < 0
    assert observer.real.max() < 0
    # faster on average (mean decay rate, trace / n); with the paper's weights the two
    # slowest observer poles (about -2.3) are slower than the slowest controller poles
    # (about -4.2): docs/reproduction.md states it
    assert observer.real.mean() < 5 * controller.real.mean()
    # separation principle: the combined loop has exactly the two sets of poles
    combined = np.sort_complex(result.poles["combined"])
    np.testing.assert_allclose(combined, np.sort_complex(np.concatenate([controller, observer])), atol=1e-6)
    # the planes decouple: K has no cross terms
    assert np.abs(result.K[0, 4:]).max() < 1e-12 * np.abs(result.K).max()
    assert np.abs(result.K[1, :4]).max() < 1e-12 * np.abs(result.K).max()


def _lqr_problems(result):
    """name -> (A, B, Q, R, the designed gain) of every LQR problem the design solves."""
    weights = load_weights()
    problems = {
        "lqr": (result.A, result.B, np.diag(weights["lqr"]["Q"]), np.diag(weights["lqr"]["R"]), result.K),
        # the observer is the dual problem: L' is the LQR gain of (A', C')
        "observer": (result.A.T, result.C.T, np.diag(weights["observer"]["Q"]), np.diag(weights["observer"]["R"]),
                     result.L.T),
    }
    for plane, m in result.mrac.items():
        problems[f"mrac.{plane}"] = (m.Ap, m.Bp, np.diag(weights["mrac"]["Q0"]),
                                     np.atleast_2d(weights["mrac"]["R0"]), m.K0)
    return problems


def _closed_loop_cost(A, B, Q, R, K):
    """S with x0' S x0 the cost of u = -K x from x0: (A-BK)'S + S(A-BK) + Q + K'RK = 0,
    solved as one linear system in vec(S) (numpy only, no Riccati or Lyapunov solver)."""
    n = A.shape[0]
    closed = A - B @ K
    identity = np.eye(n)
    operator = np.kron(identity, closed.T) + np.kron(closed.T, identity)
    rhs = -(Q + K.T @ R @ K).reshape(-1, order="F")
    return np.linalg.solve(operator, rhs).reshape(n, n, order="F")


def _hamiltonian_riccati(A, B, Q, R):
    """The stabilizing Riccati solution from the stable eigenvectors [U1; U2] of the
    Hamiltonian [[A, -B R^-1 B'], [-Q, -A']]: P = U2 U1^-1 (numpy's eig, not a CARE solver)."""
    n = A.shape[0]
    hamiltonian = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    values, vectors = np.linalg.eig(hamiltonian)
    stable = vectors[:, values.real < 0]
    assert stable.shape[1] == n  # no eigenvalue on the imaginary axis
    P = stable[n:] @ np.linalg.inv(stable[:n])
    assert np.abs(P.imag).max() < 1e-9 * np.abs(P).max()
    return P.real


@pytest.mark.parametrize("problem", ["lqr", "observer", "mrac.x", "mrac.y"])
def test_lqr_gains_solve_the_riccati_equation_and_are_optimal(result, problem):
    A, B, Q, R, K = _lqr_problems(result)[problem]
    assert np.linalg.eigvals(A - B @ K).real.max() < 0  # the closed loop is stable
    # the cost matrix of the designed gain is the Riccati solution: its residual
    # A'P + PA - P B R^-1 B' P + Q vanishes (relative to the size of its terms; measured
    # below 2e-14; 1e-4 for the gain 1.01 K), P is symmetric positive definite, K = R^-1 B'P
    P = _closed_loop_cost(A, B, Q, R, K)
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q
    assert np.abs(residual).max() < 1e-9 * np.abs(A.T @ P).max()
    assert np.abs(P - P.T).max() < 1e-9 * np.abs(P).max()
    assert np.linalg.eigvalsh((P + P.T) / 2).min() > 0
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P), rtol=0, atol=1e-9 * np.abs(K).max())
    # and it is the stabilizing solution the Hamiltonian's stable subspace gives
    np.testing.assert_allclose(P, _hamiltonian_riccati(A, B, Q, R), rtol=0, atol=1e-9 * np.abs(P).max())
    # optimality itself: any gain nearby costs more (trace S: the cost summed over unit
    # initial states), and the cost is stationary at K: the changes for K +- D agree, their
    # difference (odd in D, third order at the optimum) a small part of their sum (measured
    # at most 0.005; 0.5 to 50 for the gain 1.01 K)
    cost = np.trace(P)
    rng = np.random.default_rng(0)
    for _ in range(3):
        direction = rng.standard_normal(K.shape) * np.abs(K).max() * 1e-4
        up = np.trace(_closed_loop_cost(A, B, Q, R, K + direction)) - cost
        down = np.trace(_closed_loop_cost(A, B, Q, R, K - direction)) - cost
        assert up > 0 and down > 0
        assert abs(up - down) < 0.05 * (up + down)


@pytest.mark.paper
@pytest.mark.parametrize("plane", ["x", "y"])
def test_mrac_transform_model_and_lyapunov(result, plane):
    m = result.mrac[plane]
    idx = [0, 1, 2, 3] if plane == "x" else [4, 5, 6, 7]
    u = 0 if plane == "x" else 1
    A = result.A[np.ix_(idx, idx)]
    B = result.B[idx, u:u + 1]
    Tinv = np.linalg.inv(m.T)
    np.testing.assert_allclose(Tinv @ A @ m.T, m.Ap, atol=1e-9)
    np.testing.assert_allclose(Tinv @ B, m.Bp, atol=1e-12)
    # A_p is the companion form of the plane: last row [0, a g/l, g/l, -a]
    a = 14.0056 if plane == "x" else 25.0
    np.testing.assert_allclose(m.Ap[3], [0, a * 9.81 / 0.5, 9.81 / 0.5, -a], rtol=1e-12, atol=1e-9)
    # the ITAE model's characteristic polynomial
    np.testing.assert_allclose(np.poly(m.Am), [1, 2.1 * 20, 3.4 * 400, 2.7 * 8000, 20 ** 4], rtol=1e-12)
    assert np.linalg.eigvals(m.Am).real.max() < 0
    assert np.linalg.eigvalsh(m.P).min() > 0
    # backward error of the Lyapunov solution: residual relative to |P| |A_m| (P is of
    # order wn^4 / q, so an absolute 1e-9 is below the rounding of its own products)
    residual = m.P @ m.Am + m.Am.T @ m.P + np.diag(m.q)
    assert np.abs(residual).max() / (np.abs(m.P).max() * np.abs(m.Am).max()) < 1e-9
    # matching gain: A_p - B_p K* = A_m
    np.testing.assert_allclose(m.Ap - m.Bp @ m.K_match, m.Am, atol=1e-9)
    assert np.linalg.eigvals(m.Ap - m.Bp @ m.K0).real.max() < 0


def test_adaptive_law_sign_decreases_lyapunov_function(result):
    """Linear plane, wrong initial gain: V = e'Pe + tr(dK dK')/gamma decreases, K moves to K*."""
    m = result.mrac["x"]
    from scipy.integrate import solve_ivp

    gamma = m.gamma
    K_wrong = m.K_match * 0.7
    Bp_row = m.P[:, 3]  # B^T P = last row of P (B_p = e4)

    def rhs(t, s):
        zp, zm, K = s[:4], s[4:8], s[8:12]
        e = zm - zp
        u = -K @ zp
        dK = -gamma * (Bp_row @ e) * zp
        return np.concatenate([m.Ap @ zp + m.Bp[:, 0] * u, m.Am @ zm, dK])

    z0 = np.array([0.01, 0, 0, 0])
    solution = solve_ivp(rhs, (0, 1.0), np.concatenate([z0, np.zeros(4), K_wrong[0]]), rtol=1e-10, atol=1e-13,
                         t_eval=np.linspace(0, 1.0, 201))
    zp, zm, K = solution.y[:4], solution.y[4:8], solution.y[8:12]
    e = zm - zp
    dK = K - m.K_match.T
    V = np.einsum("it,ij,jt->t", e, m.P, e) + np.einsum("it,it->t", dK, dK) / gamma
    assert np.all(np.diff(V) <= 1e-12 * V[0])
    assert V[-1] < V[0]
    # the gain moves toward the matching gain: its displacement points to K*
    moved = K[:, -1] - K[:, 0]
    assert moved @ (m.K_match[0] - K[:, 0]) > 0
    # with the sign flipped the same run moves the gain away from K* and V grows
    def flipped(t, s):
        d = rhs(t, s)
        d[8:12] *= -1
        return d

    bad = solve_ivp(flipped, (0, 0.2), np.concatenate([z0, np.zeros(4), K_wrong[0]]), rtol=1e-10, atol=1e-13)
    bad_moved = bad.y[8:12, -1] - K_wrong[0]
    assert bad_moved @ (m.K_match[0] - K_wrong[0]) < 0


def test_weights_without_a_stabilizing_solution_give_clear_errors(result):
    weights = load_weights()
    weights["lqr"]["R"] = [0.0038, -1.0]
    with pytest.raises(DesignError, match=r"lqr\.R must be positive definite"):
        design(result.A, result.B, weights)
    weights = load_weights()
    weights["observer"]["Q"] = [10, 10, 1000]
    with pytest.raises(DesignError, match=r"observer\.Q: expected 8 diagonal entries"):
        design(result.A, result.B, weights)
    weights = load_weights()
    weights["mrac"]["q"] = [1, 0, 1, 1]
    with pytest.raises(DesignError, match=r"mrac\.q must be four positive numbers"):
        design(result.A, result.B, weights)
    # a plant the input cannot reach: not stabilizable
    B = result.B.copy()
    B[:, 1] = 0
    with pytest.raises(DesignError, match="lqr"):
        design(result.A, B)


def test_cli_prints_the_json_design_and_reads_a_config(fmu_paths, tmp_path):
    config = tmp_path / "weights.toml"
    config.write_text("[lqr]\nR = [0.01, 0.01]\n")
    run = lambda *extra: subprocess.run([sys.executable, "-m", "ip3d.cli", "design", "--json", *extra],
                                        capture_output=True, text=True, cwd=ROOT)
    default, changed = run(), run("--config", str(config))
    assert default.returncode == 0, default.stderr
    data = json.loads(default.stdout)
    for key in ("A", "B", "C", "K", "L", "poles", "mrac"):
        assert key in data
    assert set(data["poles"]) >= {"controller", "observer"}
    for plane in ("x", "y"):
        assert set(data["mrac"][plane]) >= {"Am", "Ap", "Bp", "Cp", "T", "K0", "P", "q", "gamma"}
    assert np.array(data["K"]).shape == (2, 8) and np.array(data["L"]).shape == (8, 4)
    assert changed.returncode == 0, changed.stderr
    assert np.abs(np.array(json.loads(changed.stdout)["K"]) - np.array(data["K"])).max() > 1
    config.write_text("[lqr]\nS = 1\n")
    bad = run("--config", str(config))
    assert bad.returncode != 0 and "unknown key lqr.S" in bad.stderr


@pytest.mark.paper
def test_reproduction_report_is_written_with_every_check_agreeing(result, fmu_paths, tmp_path):
    from ip3d.cosim.design.report import write_report

    path, disagreements = write_report(result, tmp_path / "reproduction.md", fmu_paths["Rig"])
    assert disagreements == []
    text = path.read_text()
    for section in ("Section 4", "Section 5", "Section 6", "Discrepancies"):
        assert section in text
    assert text.count("agrees") == 9  # A,B; Hamiltonian K, L; separation; per plane: ITAE, T, C_p
    assert "DISAGREES" not in text
    # a wrong design must show up as a disagreement, so the report can fail
    broken = design(result.A, result.B)
    broken.mrac["x"].T = broken.mrac["x"].T * 1.01 + 1e-3
    broken_path, disagreements = write_report(broken, tmp_path / "broken.md", fmu_paths["Rig"])
    assert "DISAGREES" in broken_path.read_text()
    assert len(disagreements) == 1 and "T^-1 A T = A_p" in disagreements[0]
