"""What every verification case shares: the result record, the single-contact constants and
material tables, and the closed forms of the linear spring-dashpot."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .. import runtime
from ..materials import LinearContact, Material, MaterialTable

R = 2.5e-3  # [m] ball radius used by the single-contact cases


RHO = 1500.0  # [kg/m^3]


KN = 1e5  # [N/m]


@dataclass
class CaseResult:
    name: str
    measured: float
    expected: float
    rel_error: float
    tolerance: float
    passed: bool
    description: str = ""
    details: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def _result(name, measured, expected, tol, description, relative=True, **details) -> CaseResult:
    if relative and expected != 0:
        err = abs(measured - expected) / abs(expected)
    else:
        err = abs(measured - expected)
    return CaseResult(
        name, float(measured), float(expected), float(err), float(tol), bool(err <= tol), description, details
    )


def _table(contact: LinearContact, wall: LinearContact | None = None) -> MaterialTable:
    mats = [Material("ball", RHO, 0.0), Material("wall", RHO, 0.0)]
    t = MaterialTable(mats)
    t.set_pair("ball", "ball", contact)
    t.set_pair("ball", "wall", wall if wall is not None else contact)
    return t


def _sim(table, domain=((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1)), capacity=16, dt=None, **kw):
    from ..simulation import Simulation

    runtime.ensure_init()
    return Simulation(table, domain, capacity=capacity, dt=dt, **kw)


def restitution_closed_form(beta: float) -> float:
    """Linear spring-dashpot: e = exp(-beta pi / sqrt(1 - beta^2))."""
    return math.exp(-beta * math.pi / math.sqrt(1.0 - beta * beta))


def duration_closed_form(kn: float, m_c: float, beta: float) -> float:
    """Linear spring-dashpot contact duration t_c = pi / (omega_0 sqrt(1 - beta^2))."""
    return math.pi / (math.sqrt(kn / m_c) * math.sqrt(1.0 - beta * beta))
