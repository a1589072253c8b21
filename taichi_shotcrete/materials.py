"""Materials and per-pair contact parameters (host side, plain Python).

A :class:`MaterialTable` maps material names (``aggregate``, ``mortar``, ``wall``, ...) to
indices and holds one :class:`LinearContact` per unordered pair.  The simulation copies the
table into Taichi fields, so changing a value at run time (calibration) never recompiles.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, fields, replace

from .errors import SettingError


@dataclass(frozen=True)
class Material:
    """A particle or wall material.

    Attributes:
        name: unique name.
        density: [kg/m^3] particle density (ignored for walls).
        local_damping: PFC local damping coefficient alpha [-], 0 <= alpha < 1 (docs/physics.md §3).
    """

    name: str
    density: float = 2500.0
    local_damping: float = 0.0

    def __post_init__(self) -> None:
        if not self.name:
            raise SettingError("material.name", self.name, "a non-empty string")
        if not (self.density > 0 and math.isfinite(self.density)):
            raise SettingError(f"{self.name}.density", self.density, "a finite value > 0 [kg/m^3]")
        if not (0.0 <= self.local_damping < 1.0):
            raise SettingError(f"{self.name}.local_damping", self.local_damping, "0 <= alpha < 1")


@dataclass(frozen=True)
class LinearContact:
    """Parameters of the PFC ``linear`` contact model for one material pair.

    Stiffness is given directly (``kn``, ``ks`` [N/m]) or, when ``emod`` is set, from the
    deformability method: kn = pi r^2 E*/L with r = min(R_A, R_B), L = R_A + R_B (ball-wall:
    r = L = R) and ks = kn / kratio (docs/physics.md §1).

    Attributes:
        kn: normal stiffness [N/m].
        ks: shear stiffness [N/m].
        mu: friction coefficient [-].
        beta: normal critical damping ratio [-] (Table 6 "critical damping ratio").
        beta_s: shear critical damping ratio [-] (PFC dp_sratio, default 0).
        dp_no_tension: PFC dashpot mode 1: the total normal force never becomes tensile.
        emod: effective modulus E* [Pa]; 0 means "use kn, ks directly".
        kratio: normal-to-shear stiffness ratio kappa* [-] for the modulus form.
        rolling_friction: rolling resistance coefficient mu_r [-] of the constant directional
            torque M_r = -mu_r R_eff F_n w_r/|w_r| (``contact/linear.py`` ``rolling_torque``);
            0 (default) switches it off.
        plastic_ratio: unloading over loading normal stiffness k2 / k1 [-] of the Walton-Braun
            plastic spring (``contact/plastic.py``): the contact loads along kn and unloads along
            plastic_ratio x kn, keeping a plastic overlap; restitution 1/sqrt(ratio) without
            dashpot.  1 (default): the linear elastic spring.
    """

    kn: float = 1e5
    ks: float = 1e5 * 2.0 / 7.0
    mu: float = 0.3
    beta: float = 0.0
    beta_s: float = 0.0
    dp_no_tension: bool = False
    emod: float = 0.0
    kratio: float = 1.0
    rolling_friction: float = 0.0
    plastic_ratio: float = 1.0
    viscosity: float = 0.0

    def __post_init__(self) -> None:
        for name, lo in (
            ("kn", 0.0),
            ("ks", 0.0),
            ("mu", 0.0),
            ("emod", 0.0),
            ("rolling_friction", 0.0),
            ("viscosity", 0.0),
        ):
            v = getattr(self, name)
            if not (v >= lo and math.isfinite(v)):
                raise SettingError(name, v, f"a finite value >= {lo}")
        for name in ("beta", "beta_s"):
            v = getattr(self, name)
            if not (0.0 <= v < 1.0):
                raise SettingError(name, v, "0 <= beta < 1 (critical damping ratio)")
        if not (self.kratio > 0):
            raise SettingError("kratio", self.kratio, "a value > 0")
        if not (1.0 <= self.plastic_ratio <= 1e4):
            raise SettingError("plastic_ratio", self.plastic_ratio, "1 (elastic) .. 1e4 (k2 / k1)")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True)
class ParallelBond:
    """Parameters of the linear parallel bond (PFC ``linearpbond``) for one material pair.

    Attributes:
        kn: bond normal stiffness k̄n [Pa/m].
        ks: bond shear stiffness k̄s [Pa/m].
        ten: tensile strength σ̄_c [Pa].
        coh: cohesion c̄ [Pa].
        fa_deg: friction angle φ̄ [deg] of the shear envelope τ̄_c = c̄ - σ tan φ̄.
        lam: radius multiplier λ̄ [-] (Table 6 "contact radius"): R̄ = λ̄ min(R_A, R_B).
        mcf: moment contribution factor β̄ [-] in the peak stresses.
        form_on_contact: form a bond (forces from zero) whenever this pair comes into contact.
        max_gap: g_max / R_min [-]: the bond breaks when its surfaces are farther apart than
            g_max R_min (R_min = min(R_A, R_B), ball-wall R_ball), whatever its force; 0 (the
            default): no limit.
        arm_at_contact: the bond's moment arm ends at the contact point (R_A n) while the
            pieces are apart, instead of half-way across the gap ((R_A + gap/2) n, the
            default, which at large gaps puts the shear force on an arm it does not have).
        form_min_overlap: a bond forms on contact only once the overlap reaches this share of
            R_min [-] (a pressed contact, not a touch); 0 (the default): on any contact.
        form_to_anchored: a bond forms on contact only with a wall or with a particle already
            anchored (bonded through intact bonds to a wall, ``ParticleState.anchored``); a
            particle that bonds so is anchored.  False (the default): between any two.
        yields: the bond does not break at its strength but holds there, perfectly plastic
            (``contact/parallel_bond.py``, "Yield"), and breaks only beyond ``max_gap``, which
            must then be > 0.  False (the default): Potyondy & Cundall's brittle bond.
        viscosity: the paste's plastic viscosity eta [Pa s] across the bond while its pieces
            are apart: the Stokes drag of ``contact/viscous.py`` on the relative velocity of
            the bond's ends, in parallel with the bond (with ``yields``, a Bingham element: it
            flows at its strength plus eta times the rate); 0 (the default): none.  In
            contact, the pair's own ``LinearContact.viscosity`` acts instead.
        hinge: the bond carries no moment: its twisting and bending moments stay zero, so the
            pieces turn about each other freely and the bond holds by its normal and shear
            forces alone (a paste bridge pinned to both pieces, as a liquid bridge is;
            ``contact/parallel_bond.py``, "Hinge").  False (the default): Potyondy & Cundall's
            bond, which resists turning with k̄n Ī and k̄s J̄.
        mature_s: T [s]: the bond is born weak and its strengths σ̄_c and c̄ grow in proportion to
            its age, to full at T (``contact/bonds.py``, "Maturing"): the paste's adhesion builds
            up while the pieces stay pressed together, so a stone that bounces off within T is
            held by a share of it only.  Needs ``yields`` (a young brittle bond would break at
            its first load and never form again while its pieces touch).  0 (the default): full
            strength at once.
    """

    kn: float = 1e9
    ks: float = 1e9
    ten: float = 1e6
    coh: float = 1e6
    fa_deg: float = 0.0
    lam: float = 1.0
    mcf: float = 1.0
    form_on_contact: bool = True
    max_gap: float = 0.0
    arm_at_contact: bool = False
    form_min_overlap: float = 0.0
    form_to_anchored: bool = False
    yields: bool = False
    viscosity: float = 0.0
    hinge: bool = False
    mature_s: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "kn",
            "ks",
            "ten",
            "coh",
            "lam",
            "mcf",
            "max_gap",
            "form_min_overlap",
            "viscosity",
            "mature_s",
        ):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise SettingError(f"pb_{name}", v, "a finite value >= 0")
        if not (self.lam > 0):
            raise SettingError("lambda", self.lam, "a radius multiplier > 0")
        if not (0 <= self.fa_deg < 90):
            raise SettingError("pb_fa", self.fa_deg, "0 <= friction angle < 90 [deg]")
        if self.yields and not self.max_gap > 0:
            raise SettingError(
                "pb_max_gap", self.max_gap, "> 0 for a bond that yields (it breaks only at its maximum gap)"
            )
        if self.mature_s > 0 and not self.yields:
            raise SettingError(
                "pb_mature_s",
                self.mature_s,
                "0 unless the bond yields (pb_yields = true): a maturing bond must yield",
            )

    def rupture_stretch(self) -> float:
        """δ_b = σ̄_c / k̄n [m]: the normal stretch at which the bond breaks in pure tension."""
        return self.ten / self.kn if self.kn > 0 else math.inf

    def with_rupture_stretch(self, stretch: float) -> ParallelBond:
        """The same bond with k̄n = σ̄_c / stretch (``stretch`` δ_b [m]) and k̄s = k̄n ks / kn: it
        breaks in tension after ``stretch`` whatever its strength."""
        kn = self.ten / stretch
        return replace(self, kn=kn, ks=kn * self.ks / self.kn if self.kn > 0 else kn)

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


def did_you_mean(word: str, choices) -> str:
    """A 'did you mean' hint for a misspelt name, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"did you mean '{close[0]}'?" if close else ""


@dataclass
class MaterialTable:
    """Materials by name and the contact parameters of every unordered pair.

    Args:
        materials: the materials; walls are materials too.
        max_materials: capacity of the Taichi pair table (compile-time).
    """

    materials: list[Material]
    max_materials: int = 8
    _pairs: dict[tuple[int, int], LinearContact] = field(default_factory=dict)
    _bonds: dict[tuple[int, int], ParallelBond] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [m.name for m in self.materials]
        if len(set(names)) != len(names):
            raise SettingError("materials", names, "unique names")
        if not (1 <= len(self.materials) <= self.max_materials):
            raise SettingError(
                "materials", len(self.materials), f"between 1 and max_materials={self.max_materials}"
            )

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.materials]

    def index(self, name: str) -> int:
        """The index of a material, or a clear error naming the known ones."""
        for i, m in enumerate(self.materials):
            if m.name == name:
                return i
        raise SettingError(
            "material", name, f"one of {', '.join(self.names)}", did_you_mean(name, self.names)
        )

    def __getitem__(self, name: str) -> Material:
        return self.materials[self.index(name)]

    def set_pair(self, a: str, b: str, params: LinearContact | None = None, **kw) -> None:
        """Set the contact parameters of pair (a, b); keyword arguments override fields."""
        i, j = sorted((self.index(a), self.index(b)))
        base = params if params is not None else self._pairs.get((i, j), LinearContact())
        for k in kw:
            if k not in LinearContact.keys():
                raise SettingError(
                    f"contacts.{a}_{b}.{k}",
                    kw[k],
                    f"one of {', '.join(LinearContact.keys())}",
                    did_you_mean(k, LinearContact.keys()),
                )
        self._pairs[(i, j)] = replace(base, **kw)

    def pair(self, i: int, j: int) -> LinearContact:
        """Parameters of pair (i, j) by index; a pair never set has none (KeyError)."""
        key = (min(i, j), max(i, j))
        if key not in self._pairs:
            raise SettingError(
                "contacts",
                f"{self.materials[key[0]].name}_{self.materials[key[1]].name}",
                "a contact model set for every pair of materials that can touch",
            )
        return self._pairs[key]

    def has_pair(self, i: int, j: int) -> bool:
        return (min(i, j), max(i, j)) in self._pairs

    def any_pair(self, test) -> bool:
        """Does ``test(LinearContact)`` hold for a pair of the table that has a contact model?"""
        return any(test(p) for p in self._pairs.values())

    def set_bond(self, a: str, b: str, params: ParallelBond | None = None, **kw) -> None:
        """Give pair (a, b) a parallel bond; ``params=None`` and no keywords removes it."""
        i, j = sorted((self.index(a), self.index(b)))
        if params is None and not kw:
            self._bonds.pop((i, j), None)
            return
        base = params if params is not None else self._bonds.get((i, j), ParallelBond())
        for k in kw:
            if k not in ParallelBond.keys():
                raise SettingError(
                    f"contacts.{a}_{b}.{k}",
                    kw[k],
                    f"one of {', '.join(ParallelBond.keys())}",
                    did_you_mean(k, ParallelBond.keys()),
                )
        self._bonds[(i, j)] = replace(base, **kw)

    def bond(self, i: int, j: int) -> ParallelBond | None:
        """Bond parameters of pair (i, j) by index, or None if the pair does not bond."""
        return self._bonds.get((min(i, j), max(i, j)))

    @property
    def any_bond(self) -> bool:
        return bool(self._bonds)
