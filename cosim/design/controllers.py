"""Controller design from the model: LQR, full-order observer, MRAC (paper sections 4-6).

A and B come from the Rig FMU's directional derivatives (:mod:`ip3d.cosim.design.linearize`); the
weights from ``cosim/design/design_defaults.toml`` or a user TOML file. Everything is returned
as one :class:`Design` that ``ip3d design --json`` prints.
"""
from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from ip3d.cosim.design.linearize import STATE_ORDER

__all__ = ["DesignError", "Design", "PlaneMRAC", "load_weights", "design", "quiet_design", "itae_model",
           "controllable_canonical", "design_from_fmu", "MEASURED", "PLANES"]

DEFAULTS = Path(__file__).with_name("design_defaults.toml")
MEASURED = ("psi", "x", "theta", "y")
# plane name -> (state indices in STATE_ORDER, input index); outputs of a plane: angle, position
PLANES = {"x": ((0, 1, 2, 3), 0), "y": ((4, 5, 6, 7), 1)}
ITAE4 = (1.0, 2.1, 3.4, 2.7, 1.0)  # s^4 + 2.1 wn s^3 + 3.4 wn^2 s^2 + 2.7 wn^3 s + wn^4


class DesignError(ValueError):
    """Weights or a model for which the design has no valid solution (names which)."""


@dataclass
class PlaneMRAC:
    """MRAC design of one plane (x: psi and x driven by Vx; y: theta and y by Vy)."""

    Am: np.ndarray
    Bm: np.ndarray
    Ap: np.ndarray
    Bp: np.ndarray
    Cp: np.ndarray
    T: np.ndarray
    K0: np.ndarray
    K_match: np.ndarray
    P: np.ndarray
    q: np.ndarray
    gamma: float
    wn: float


@dataclass
class Design:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    poles: dict
    margins: dict
    mrac: dict
    weights: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        def rows(m):
            return np.atleast_2d(np.asarray(m, dtype=float)).tolist()

        def poles(p):
            return [[float(z.real), float(z.imag)] for z in sorted(p, key=lambda z: (z.real, z.imag))]

        return {
            "A": rows(self.A), "B": rows(self.B), "C": rows(self.C), "K": rows(self.K), "L": rows(self.L),
            "poles": {k: poles(v) for k, v in self.poles.items()},
            "margins": self.margins,
            "mrac": {name: {"Am": rows(p.Am), "Ap": rows(p.Ap), "Bp": rows(p.Bp), "Cp": rows(p.Cp),
                            "T": rows(p.T), "K0": rows(p.K0), "K_match": rows(p.K_match), "P": rows(p.P),
                            "q": [float(v) for v in p.q], "gamma": p.gamma, "wn": p.wn}
                     for name, p in self.mrac.items()},
            "weights": self.weights,
            "units": "SI; state order psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot; poles as [re, im] in 1/s",
        }


def _matrix(value, size, where):
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        array = np.diag(array)
    if array.shape != (size, size):
        raise DesignError(f"{where}: expected {size} diagonal entries or a {size}x{size} matrix, got shape {array.shape}")
    if not np.allclose(array, array.T):
        raise DesignError(f"{where}: must be symmetric")
    return array


def load_weights(config: Path | None = None) -> dict:
    """The design weights: the defaults, overridden key by key by ``config``."""
    weights = tomllib.loads(DEFAULTS.read_text())
    if config is not None:
        try:
            user = tomllib.loads(Path(config).read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as error:
            raise DesignError(f"{config}: {error}") from None
        except UnicodeDecodeError as error:
            raise DesignError(f"{config}: not a UTF-8 text file (byte 0x{error.object[error.start]:02x} at offset "
                              f"{error.start}); TOML is UTF-8") from None
        except OSError as error:
            raise DesignError(f"{config}: {error.strerror}") from None
        for section, values in user.items():
            if section not in weights or not isinstance(values, dict):
                raise DesignError(f"{config}: unknown section [{section}] (known: {', '.join(weights)})")
            for key, value in values.items():
                if key not in weights[section]:
                    raise DesignError(f"{config}: unknown key {section}.{key} (known: {', '.join(weights[section])})")
                _check_weight(value, weights[section][key], f"{config}: {section}.{key}")
                weights[section][key] = value
    return weights


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_weight(value, default, where: str) -> None:
    """A weight of the kind its default is: a finite number, or a list of finite numbers
    (a diagonal) or of such lists (a matrix); DesignError naming the key otherwise."""
    if _is_number(default):
        if not (_is_number(value) and math.isfinite(value)):
            raise DesignError(f"{where} must be a finite number, got {value!r}")
        return
    if _is_number(value) and math.isfinite(value):  # a 1x1 weight (R0) may be a plain number
        return
    matrix = isinstance(value, list) and value and all(isinstance(row, list) for row in value)
    rows = value if matrix else [value]
    for row in rows:
        if not (isinstance(row, list) and row and all(_is_number(v) and math.isfinite(v) for v in row)
                and (not matrix or len(row) == len(rows))):  # a matrix is square
            raise DesignError(f"{where} must be a list of finite numbers (a diagonal) or a square list of such "
                              f"lists (a matrix), got {value!r}")


def _check_weights(Q, R, where):
    r_eig = np.linalg.eigvalsh(R)
    if r_eig.min() <= 0:
        raise DesignError(f"{where}.R must be positive definite (smallest eigenvalue {r_eig.min():g})")
    q_eig = np.linalg.eigvalsh(Q)
    if q_eig.min() < -1e-12 * max(1.0, abs(q_eig).max()):
        raise DesignError(f"{where}.Q must be positive semidefinite (smallest eigenvalue {q_eig.min():g})")


def lqr(A, B, Q, R, where):
    """LQR gain via the continuous algebraic Riccati equation, with checked weights."""
    _check_weights(Q, R, where)
    try:
        X = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as error:
        raise DesignError(f"{where}: no stabilizing Riccati solution ({error})") from None
    K = np.linalg.solve(R, B.T @ X)
    if np.linalg.eigvals(A - B @ K).real.max() >= 0:
        raise DesignError(f"{where}: the Riccati solution does not stabilize the loop "
                          "(is (A, B) stabilizable and (A, Q) detectable?)")
    return K


def _planewise_lqr(A, B, Q, R, where, state_blocks, input_blocks):
    """:func:`lqr`, one plane at a time when the problem decouples exactly into the planes.

    When A, B, Q and R have no entry coupling one plane's states or inputs with another's
    (exact zeros: the Rig's Jacobian holds them exactly), the Riccati solution is block
    diagonal and so is the gain: solved per plane, its cross-plane entries are exact zeros
    instead of the solver's rounding noise (1e-11 here, different on every BLAS), which
    would otherwise be written into Controllers/Design.mo. Any coupling: one solve of the
    whole problem.
    """
    n, m = B.shape
    plane_of_state = np.empty(n, int)
    plane_of_input = np.empty(m, int)
    for plane, (states, inputs) in enumerate(zip(state_blocks, input_blocks)):
        plane_of_state[list(states)] = plane
        plane_of_input[list(inputs)] = plane
    coupled = ((A != 0) & (plane_of_state[:, None] != plane_of_state[None, :])).any() \
        or ((Q != 0) & (plane_of_state[:, None] != plane_of_state[None, :])).any() \
        or ((B != 0) & (plane_of_state[:, None] != plane_of_input[None, :])).any() \
        or ((R != 0) & (plane_of_input[:, None] != plane_of_input[None, :])).any()
    if coupled:
        return lqr(A, B, Q, R, where)
    _check_weights(Q, R, where)  # the whole weights, as the coupled solve checks them
    K = np.zeros((m, n))
    for states, inputs in zip(state_blocks, input_blocks):
        s, u = list(states), list(inputs)
        K[np.ix_(u, s)] = lqr(A[np.ix_(s, s)], B[np.ix_(s, u)], Q[np.ix_(s, s)], R[np.ix_(u, u)], where)
    return K


def itae_model(wn: float):
    """A_m, B_m of the 4th-order ITAE reference model in companion form."""
    coefficients = np.array(ITAE4[1:]) * wn ** np.arange(1, 5)  # 2.1 wn, 3.4 wn^2, 2.7 wn^3, wn^4
    Am = np.diag(np.ones(3), 1)
    Am[3, :] = -coefficients[::-1]  # [-wn^4, -2.7 wn^3, -3.4 wn^2, -2.1 wn]
    return Am, np.array([[0.0], [0.0], [0.0], [1.0]])


def controllable_canonical(A, B):
    """A_p, B_p (companion form, B_p = e_n) and T with T^-1 A T = A_p, T^-1 B = B_p."""
    n = A.shape[0]
    char = np.poly(A)  # [1, a_{n-1}, ..., a_0]
    Ap = np.diag(np.ones(n - 1), 1)
    Ap[-1, :] = -char[1:][::-1]
    Bp = np.zeros((n, 1))
    Bp[-1, 0] = 1.0
    ctrb = np.column_stack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    ctrb_p = np.column_stack([np.linalg.matrix_power(Ap, k) @ Bp for k in range(n)])
    if np.linalg.matrix_rank(ctrb) < n:
        raise DesignError("the plane is not controllable: no controllable canonical form")
    T = ctrb @ np.linalg.inv(ctrb_p)
    return Ap, Bp, T


def _margins(A, B, K):
    """Classical margins of a single-input loop u = -K x broken at the plant input."""
    import control

    loop = control.ss(A, B, K, np.zeros((K.shape[0], B.shape[1])))
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(loop)

    def finite(value):
        return None if value is None or not np.isfinite(value) else float(value)

    return {"gain_margin": finite(gm), "gain_margin_dB": finite(20 * np.log10(gm)) if gm and np.isfinite(gm) and gm > 0 else None,
            "phase_margin_deg": finite(pm), "stability_margin": finite(sm),
            "phase_crossover_rad_s": finite(wpc), "gain_crossover_rad_s": finite(wgc)}


def design(A, B, weights: dict | None = None) -> Design:
    """All controller gains from the linear model.

    Parameters
    ----------
    A : ndarray, shape (8, 8)
        State matrix in the order psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot.
    B : ndarray, shape (8, 2)
        Input matrix, inputs Vx, Vy [V].
    weights : dict, optional
        As :func:`load_weights` returns (default: the paper's weights).
    """
    weights = weights or load_weights()
    A, B = np.asarray(A, float), np.asarray(B, float)
    C = np.zeros((4, 8))
    for row, name in enumerate(MEASURED):
        C[row, STATE_ORDER.index(name)] = 1.0
    K = _planewise_lqr(A, B, _matrix(weights["lqr"]["Q"], 8, "lqr.Q"), _matrix(weights["lqr"]["R"], 2, "lqr.R"),
                       "lqr", [idx for idx, _ in PLANES.values()], [[u] for _, u in PLANES.values()])
    L = _planewise_lqr(A.T, C.T, _matrix(weights["observer"]["Q"], 8, "observer.Q"),
                       _matrix(weights["observer"]["R"], 4, "observer.R"), "observer",
                       [idx for idx, _ in PLANES.values()], [[0, 1], [2, 3]]).T  # C's rows: psi, x | theta, y
    combined = np.block([[A, -B @ K], [L @ C, A - B @ K - L @ C]])
    poles = {"controller": np.linalg.eigvals(A - B @ K), "observer": np.linalg.eigvals(A - L @ C),
             "combined": np.linalg.eigvals(combined)}
    margins = {}
    for plane, (idx, u) in PLANES.items():
        ix = np.ix_(idx, idx)
        margins[plane] = _margins(A[ix], B[list(idx), u:u + 1], K[u:u + 1, list(idx)])

    m = weights["mrac"]
    wn, gamma = float(m["wn"]), float(m["gamma"])
    if wn <= 0 or gamma <= 0:
        raise DesignError(f"mrac.wn and mrac.gamma must be > 0 (got {wn}, {gamma})")
    q = np.asarray(m["q"], float)
    if q.shape != (4,) or (q <= 0).any():
        raise DesignError("mrac.q must be four positive numbers (Q = diag(q) positive definite)")
    Am, Bm = itae_model(wn)
    P = scipy.linalg.solve_continuous_lyapunov(Am.T, -np.diag(q))
    mrac = {}
    for plane, (idx, u) in PLANES.items():
        Ai = A[np.ix_(idx, idx)]
        Bi = B[list(idx), u:u + 1]
        Ap, Bp, T = controllable_canonical(Ai, Bi)
        Cp = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]]) @ T
        K0 = lqr(Ap, Bp, _matrix(m["Q0"], 4, "mrac.Q0"), _matrix([m["R0"]] if np.isscalar(m["R0"]) else m["R0"], 1, "mrac.R0"), "mrac")
        K_match = (Ap - Am)[3:4, :]  # A_p - B_p K* = A_m
        mrac[plane] = PlaneMRAC(Am, Bm, Ap, Bp, Cp, T, K0, K_match, P, q, gamma, wn)
    return Design(A, B, C, K, L, poles, margins, mrac, weights)


def design_from_fmu(fmu: Path, weights: dict | None = None) -> Design:
    """Linearize a plant FMU with the Rig's interface (inputs Vx, Vy; the eight states of
    STATE_ORDER as outputs) at the upright equilibrium and design from it.

    Raises
    ------
    DesignError
        For a file that is no FMU with that interface (naming the file and what is wrong).
    """
    import zipfile

    from ip3d.cosim.blocks import BlockError
    from ip3d.cosim.design.linearize import linearize_fmu

    try:
        A, B = linearize_fmu(fmu)
    except (ValueError, BlockError, OSError, zipfile.BadZipFile, KeyError) as error:
        raise DesignError(f"{fmu}: not a plant FMU with the Rig's interface (inputs Vx, Vy; outputs "
                          f"{', '.join(STATE_ORDER)}): {error}") from None
    return quiet_design(A, B, weights)


def quiet_design(A, B, weights: dict | None = None) -> Design:
    """:func:`design` with numpy's and scipy's floating-point warnings kept from the user's
    terminal: extreme weights (Q = 1e300) overflow inside the solvers, and the design says
    what failed (DesignError), or its gains are checked finite, instead of a warning line."""
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        result = design(A, B, weights)
    if caught and not all(np.isfinite(np.asarray(m, float)).all() for m in (result.K, result.L)):
        raise DesignError(f"the design's gains are not finite ({caught[0].message}): weights too extreme?")
    return result
