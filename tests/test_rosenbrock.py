"""The shell's Rodas4 (fmus/shell/rosenbrock.c) on its own, through ctypes: its order (4, the
embedded estimate's local error O(h^4)), the df/dt term of a non-autonomous problem, and
its L-stability on a mode of -1e6 /s with steps of 0.1 s, and the refusal of a step too long
for a mode that grows (an L-stable method would damp it)."""
from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest

from ip3d.fmus.codegen import SHELL_DIR

STAGES = 6
RHS = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.POINTER(ctypes.c_double),
                       ctypes.POINTER(ctypes.c_double))
JAC = RHS  # (context, t, x, out) as well
P = ctypes.POINTER(ctypes.c_double)


class Rosenbrock(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("rhs", RHS), ("jac", JAC), ("context", ctypes.c_void_p), ("nominal", P),
                ("f0", P), ("dfdx", P), ("dfdt", P), ("lu", P), ("pivot", ctypes.POINTER(ctypes.c_int)),
                ("u", P * STAGES), ("y", P), ("r", P)]


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    out = tmp_path_factory.mktemp("rosenbrock") / "librosenbrock.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-std=c99", f"-I{SHELL_DIR}", str(SHELL_DIR / "rosenbrock.c"),
                    str(SHELL_DIR / "integrators.c"), "-lm", "-o", str(out)], check=True)
    lib = ctypes.CDLL(str(out))
    lib.ip3d_ros_prepare.argtypes = [ctypes.POINTER(Rosenbrock), ctypes.c_double, P, ctypes.c_double]
    lib.ip3d_ros_step.argtypes = [ctypes.POINTER(Rosenbrock), ctypes.c_double, ctypes.c_double, P, ctypes.c_double, P, P]
    return lib


class Method:
    """Rodas4 on y' = lam (y - sin t) + cos t (exact: sin t + (y0 - 0) exp(lam t)) and a second,
    uncoupled state z' = -z (exact: exp(-t))."""

    def __init__(self, library, lam):
        self.lib, n = library, 2
        self.keep = []

        def rhs(context, t, x, out):
            out[0] = lam * (x[0] - np.sin(t)) + np.cos(t)
            out[1] = -x[1]
            return 0

        def jac(context, t, x, out):  # column-major 2 x 2
            out[0], out[1], out[2], out[3] = lam, 0.0, 0.0, -1.0
            return 0

        self.g = Rosenbrock()
        self.g.n, self.g.rhs, self.g.jac = n, RHS(rhs), JAC(jac)
        self.g.nominal = None

        def vector(size):
            v = (ctypes.c_double * size)()
            self.keep.append(v)
            return ctypes.cast(v, P)

        self.g.f0, self.g.dfdx, self.g.dfdt, self.g.lu = vector(n), vector(n * n), vector(n), vector(n * n)
        pivot = (ctypes.c_int * n)()
        self.keep.append(pivot)
        self.g.pivot = ctypes.cast(pivot, ctypes.POINTER(ctypes.c_int))
        for s in range(STAGES):
            self.g.u[s] = vector(n)
        self.g.y, self.g.r = vector(n), vector(n)
        self.rhs = rhs

    def one_step(self, y0, h, rtol=1e-6):
        """One step of h from (0, y0): the end point and the error norm."""
        x, out, err = (ctypes.c_double * 2)(*y0), (ctypes.c_double * 2)(), ctypes.c_double()
        self.rhs(None, 0.0, x, self.g.f0)
        assert self.lib.ip3d_ros_prepare(ctypes.byref(self.g), 0.0, x, h) == 0
        assert self.lib.ip3d_ros_step(ctypes.byref(self.g), rtol, 0.0, x, h, out, ctypes.byref(err)) == 0
        return np.array(out[:]), err.value

    def integrate(self, y0, t_end, steps, rtol=1e-6):
        """Equal steps from (0, y0): the end point and the largest error norm of the steps."""
        x, out, err = (ctypes.c_double * 2)(*y0), (ctypes.c_double * 2)(), ctypes.c_double()
        h, worst = t_end / steps, 0.0
        for k in range(steps):
            t = k * h
            self.rhs(None, t, x, self.g.f0)
            assert self.lib.ip3d_ros_prepare(ctypes.byref(self.g), t, x, h) == 0
            assert self.lib.ip3d_ros_step(ctypes.byref(self.g), rtol, t, x, h, out, ctypes.byref(err)) == 0
            x[0], x[1] = out[0], out[1]
            worst = max(worst, err.value)
        return np.array(x[:]), worst


def test_rodas4_has_order_four_and_an_error_estimate_of_order_three(library):
    method = Method(library, -1.0)
    exact = np.array([np.sin(1.0) + np.exp(-1.0), np.exp(-1.0)])
    errors, estimates = [], []
    for steps in (10, 20, 40, 80):
        end, worst = method.integrate([1.0, 1.0], 1.0, steps)
        errors.append(np.max(np.abs(end - exact)))
        estimates.append(worst)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 4) < 0.25), orders  # the global error of order 4 (df/dt included)
    local = np.log2(np.array(estimates[:-1]) / np.array(estimates[1:]))
    assert np.all(np.abs(local - 4) < 0.35), local  # the local error estimate: O(h^4)


def test_rodas4_is_stable_far_beyond_the_fast_mode(library):
    # h = 0.1 is 1e5 times the fast mode's time constant: an explicit method would explode
    end, _ = Method(library, -1e6).integrate([1.0, 1.0], 1.0, 10)
    assert abs(end[0] - np.sin(1.0)) < 1e-8 and abs(end[1] - np.exp(-1.0)) < 1e-5


def test_a_step_too_long_for_a_growing_mode_is_rejected(library):
    """y' = 1e6 (y - sin t) + cos t grows like exp(1e6 t): a step of 0.1 s would give a decaying
    value (R(z) -> 0 as z -> +inf), so it is rejected; one that resolves the growth is taken."""
    method = Method(library, 1e6)
    _, err = method.one_step([1e-9, 1.0], 0.1)
    assert err >= 1e10  # rejected: the step size shrinks
    end, err = method.one_step([1e-9, 1.0], 1e-7)  # h * lam = 0.1
    assert err < 1.0 and end[0] == pytest.approx(1e-9 * np.exp(0.1) + np.sin(1e-7), rel=1e-6)
