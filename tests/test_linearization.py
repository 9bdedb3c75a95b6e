"""Rig linearized at the upright equilibrium through the FMU's directional derivatives."""
from __future__ import annotations

import numpy as np
import pytest

from ip3d.cosim.design.linearize import linearize_fmu


def paper_matrices(l=0.5, g=9.81, a_x=14.0056, b_x=0.3375, a_y=25.0, b_y=0.5975):
    """A and B of paper section 4, assembled by hand from sections 2 and 3."""
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    for (a, b, col), offset in (((a_x, b_x, 0), 0), ((a_y, b_y, 1), 4)):
        # angle' = rate; rate' = (g/l) angle - cart_acc / l; pos' = vel; vel' = -a vel + b V
        A[offset, offset + 1] = 1
        A[offset + 1, offset] = g / l
        A[offset + 1, offset + 3] = a / l
        B[offset + 1, col] = -b / l
        A[offset + 2, offset + 3] = 1
        A[offset + 3, offset + 3] = -a
        B[offset + 3, col] = b
    return A, B


def linearize(path, tmp_path, parameters=None):
    return linearize_fmu(path, parameters=parameters)


@pytest.mark.paper
def test_linearization_equals_paper_section_4(fmu_paths, tmp_path):
    A, B = linearize(fmu_paths["Rig"], tmp_path)
    A_ref, B_ref = paper_matrices()
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(B, B_ref, rtol=0, atol=1e-9)


@pytest.mark.paper
def test_linearization_follows_parameters(fmu_paths, tmp_path):
    """The Jacobian is symbolic in the parameters, not frozen at their defaults."""
    values = {"l": 0.8, "a_x": 10.0, "b_y": 0.4}
    A, B = linearize(fmu_paths["Rig"], tmp_path)
    A2, B2 = linearize(fmu_paths["Rig"], tmp_path, values)  # set before initialization
    A_ref, B_ref = paper_matrices(l=0.8, a_x=10.0, b_y=0.4)
    np.testing.assert_allclose(A2, A_ref, atol=1e-9)
    np.testing.assert_allclose(B2, B_ref, atol=1e-9)
    assert np.abs(A2 - A).max() > 1

