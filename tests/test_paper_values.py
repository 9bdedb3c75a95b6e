"""The paper's printed results side by side with ours (docs/reproduction.md)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from ip3d.cosim.design import paper_values as paper
from ip3d.cosim.design.controllers import design, itae_model
from ip3d.cosim.design.report import analytic_matrices, closed_form_terms_check, corrected_P_terms, write_report
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def result():
    return design(*analytic_matrices())  # the FMU's linearization equals these (tests/test_design.py)


def test_every_printed_coefficient_of_P_is_right_and_one_exponent_is_a_misprint():
    checks = closed_form_terms_check()
    assert len(checks) == 40 and all(c["coefficient_ok"] for c in checks)
    wrong = [(c["i"], c["j"], c["k"], c["exponent"], c["scaling_exponent"]) for c in checks if not c["printed_ok"]]
    assert wrong == [(1, 1, 4, 3, 5)]  # 75 wn^3 q4/421 in p11 must be 75 wn^5 q4/421
    assert all(c["scaled_ok"] for c in checks)


def test_corrected_closed_form_equals_the_numerical_lyapunov_solution_entry_by_entry():
    terms = corrected_P_terms(closed_form_terms_check())
    for q, wn in (([1.0, 1.0, 1.0, 1.0], 20.0), ([2.0, 0.3, 5.0, 7.0], 7.5)):
        Am, _ = itae_model(wn)
        numerical = scipy.linalg.solve_continuous_lyapunov(Am.T, -np.diag(q))
        closed = paper.closed_form_P(q, wn, terms)
        np.testing.assert_allclose(closed, numerical, rtol=1e-9, atol=1e-12 * np.abs(numerical).max())
        # the printed form differs only in p11, where the misprint is
        printed = paper.closed_form_P(q, wn)
        differs = ~np.isclose(printed, numerical, rtol=1e-9, atol=1e-12 * np.abs(numerical).max())
        assert differs.nonzero() == (np.array([0]), np.array([0]))


def test_a_wrong_printed_coefficient_is_caught(monkeypatch):
    terms = dict(paper.P_TERMS)
    (c, e), *rest = terms[(2, 3)]
    terms[(2, 3)] = ((c * 1.001, e), *rest)
    monkeypatch.setattr(paper, "P_TERMS", terms)
    bad = [(x["i"], x["j"], x["k"]) for x in closed_form_terms_check() if not x["coefficient_ok"]]
    assert bad == [(2, 3, 1)]


def test_report_has_the_side_by_side_table_with_every_printed_number(result, tmp_path):
    text = write_report(result, tmp_path / "reproduction.md", Path("Rig.fmu"))[0].read_text()
    section = text[text.index("## The paper side by side"):text.index("## Discrepancies")]
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| quantity")
            and not line.startswith("| entry") and not line.startswith("| p")]
    # 8 gains of K + its zeros, 4 of A_p, 3 of C_p, 6 of T, 4 of K0, gamma
    assert len(rows) == 8 + 1 + 4 + 3 + 6 + 4 + 1
    assert all(row.count("|") == 7 and row.split("|")[6].strip() for row in rows)  # every row explained
    t33 = next(row for row in rows if "| t33 |" in row)
    assert "misprint (sign)" in t33 and "+199.85%" in t33
    x_gain = next(row for row in rows if row.startswith("| K (eq. 9), Vx | x |"))
    assert "| 500 | 512.989 | +2.60% |" in x_gain
    assert "the term of q4 in p11 is printed with wn^3; the scaling requires wn^5" in section
    assert "corrected closed form against the numerical P: largest difference" in section
    assert "holds" in section and "FAILS" not in section


def test_committed_report_has_the_table():
    text = (ROOT / "docs" / "reproduction.md").read_text()
    assert "## The paper side by side" in text and "| T (eq. 13) | t33 |" in text
