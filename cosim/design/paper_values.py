"""The paper's printed results (../shared/spec/paper-values.md), for the reproduction report.

These numbers are only compared with the design, never fed into it. Symbols as in the
paper; the symbolic entries (0.338/l, 14 g/l, ...) are evaluated with g = 9.81 m/s^2 and
l = 0.5 m, as the paper says.
"""
from __future__ import annotations

from fractions import Fraction as F

import numpy as np

__all__ = ["G", "L_ROD", "LQR_K", "AP_LAST_ROW", "CP", "T", "K0", "GAMMA", "P_TERMS",
           "closed_form_P", "wn_exponent"]

G, L_ROD = 9.81, 0.5  # [m/s^2], [m]
_B = 0.338  # the paper's b_x to three digits

# eq. 9, u = -K X: the printed rows of K (without the leading minus: K = -these), on
# (psi, psi', x, x') for Vx and (theta, theta', y, y') for Vy; the rest is printed 0
LQR_K = {"x": (874.0, 194.0, 500.0, 335.0), "y": (819.0, 182.0, 513.0, 332.0)}
AP_LAST_ROW = (0.0, 14 * G / L_ROD, G / L_ROD, -14.0)  # eq. 12, xz plane
CP = ((0.0, 0.0, -_B / L_ROD, 0.0), (-_B * G / L_ROD, 0.0, _B, 0.0))  # eq. 12
T = ((0.0, 0.0, -_B / L_ROD, 0.0),  # eq. 13, as printed: X = T z_p
     (0.0, 0.0, 0.0, -_B / L_ROD),
     (-_B * G / L_ROD, 0.0, -_B, 0.0),
     (0.0, -_B * G / L_ROD, 0.0, _B))
K0 = (1147.1, 940.8, 213.2, 12.1)  # xz plane, LQR on (A_p, B_p)
GAMMA = 1000.0  # eq. 15: the factor 1e3

# eq. 18 as printed: p_ij = sum_k coefficient_k * wn^exponent_k * q_k, per (i, j) (1-based)
P_TERMS = {
    (1, 1): ((F(18587, 8420), -1), (F(370, 1263), 1), (F(175, 1263), 3), (F(75, 421), 3)),
    (1, 2): ((F(9747, 4210), -2), (F(245, 842), 0), (F(315, 842), 2), (F(405, 842), 4)),
    (1, 3): ((F(33923, 25260), -3), (F(175, 1263), -1), (F(75, 421), 1), (F(590, 1263), 3)),
    (1, 4): ((F(1, 2), -4), (F(0), 0), (F(0), 0), (F(0), 0)),
    (2, 2): ((F(81679, 25260), -3), (F(2767, 1684), -1), (F(6583, 5052), 1), (F(7261, 5052), 3)),
    (2, 3): ((F(4403, 2105), -4), (F(833, 842), -2), (F(325, 421), 0), (F(1377, 842), 2)),
    (2, 4): ((F(361, 421), -5), (F(370, 1263), -3), (F(175, 1263), -1), (F(75, 421), 1)),
    (3, 3): ((F(18067, 12630), -5), (F(1329, 1684), -3), (F(6329, 5052), -1), (F(12227, 5052), 1)),
    (3, 4): ((F(259, 421), -6), (F(245, 842), -4), (F(315, 842), -2), (F(405, 842), 0)),
    (4, 4): ((F(370, 1263), -7), (F(175, 1263), -5), (F(75, 421), -3), (F(590, 1263), -1)),
}


def wn_exponent(i: int, j: int, k: int) -> int:
    """The power of wn that the term of q_k in p_ij must have (1-based indices).

    A_m(wn) = wn D A_m(1) D^-1 with D = diag(1, wn, wn^2, wn^3), so P = D^-1 X D^-1 / wn
    where X solves the wn = 1 equation with q_k scaled by wn^(2k-2): the term of q_k in
    p_ij goes as wn^(2k - i - j - 1).
    """
    return 2 * k - i - j - 1


def closed_form_P(q, wn: float, terms=None) -> np.ndarray:
    """P of eq. 18 for Lyapunov weights ``q`` (4 numbers) and ``wn`` [rad/s].

    ``terms`` defaults to the printed :data:`P_TERMS`; pass a corrected copy to evaluate it.
    """
    terms = P_TERMS if terms is None else terms
    P = np.zeros((4, 4))
    for (i, j), row in terms.items():
        P[i - 1, j - 1] = P[j - 1, i - 1] = sum(float(c) * wn ** e * qk for (c, e), qk in zip(row, q))
    return P
