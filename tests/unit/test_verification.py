"""The physics verification cases (the same ones ``shotcrete verify`` runs)."""

import pytest

from taichi_shotcrete.verification import CASES


@pytest.mark.parametrize("name", list(CASES))
def test_case(name):
    r = CASES[name]()
    assert r.passed, (
        f"{name}: measured {r.measured:.8g}, closed form {r.expected:.8g}, "
        f"error {r.rel_error:.3g} > tolerance {r.tolerance:.3g} ({r.description}; {r.details})"
    )


def test_cases_exercise_contacts():
    """The invariant cases must actually contain collisions, or they test nothing."""
    mom = CASES["momentum"]()
    assert mom.details["contacts_sampled"] > 0
    en = CASES["energy"]()
    assert en.details["contact_steps"] > 100
