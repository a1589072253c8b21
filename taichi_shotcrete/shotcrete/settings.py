"""Settings of the shotcrete spraying scene, with presets and ``key=value`` overrides.

Every setting has a unit, an allowed range and a meaning, declared once with the field
(:func:`setting`): the checks of :meth:`SprayConfig.validate` and the settings page
(``docs/settings.md``, :func:`settings_markdown`) are made from the same declaration.  A bad
value raises a :class:`~taichi_shotcrete.errors.SettingError` naming it, before any work
starts.

This file is longer than 500 lines because each of the scene's settings (79) is declared here
once, with its unit, range and meaning.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields

from ..errors import SettingError
from ..materials import did_you_mean


def setting(default, doc: str, unit: str = "", lo=None, hi=None, allowed: str | None = None, group: str = ""):
    """A scene setting: its default, meaning, unit and allowed range [lo, hi] (checked by
    ``validate``; ``allowed`` replaces the range's wording in the error message and the page)."""
    return field(
        default=default,
        metadata={"doc": doc, "unit": unit, "lo": lo, "hi": hi, "allowed": allowed, "group": group},
    )


G_DESIGN = "design factors (the paper's Table 3)"
G_MIX = "mix (paper section 3.2, Table 4)"
G_DAMP = "local damping and relaxation"
G_NOZZLE = "nozzle and batch"
G_TABLE = "contact table (paper Table 6)"
G_BOND = "bonds: how paste holds"
#: the choices of ``bond_formation`` (``contacts.py`` applies them)
BOND_FORMATIONS = ("contact", "impact", "generation")
G_RUN = "run control and measurement"
G_SCALE = "calibration scales (x Table 6)"
G_EFFECT = "candidate effects (all off by default)"


@dataclass(frozen=True)
class SprayConfig:
    """One spraying run.  SI units unless the name says otherwise.

    Geometry (``docs/physics.md`` §4; the paper gives no nozzle dimensions, so these are
    documented defaults, ``geometry.py``): an inlet pipe of radius ``pipe_radius_mm`` feeds a
    converging cone down to ``outlet_radius_mm``; the cone's *half* angle is
    ``contraction_angle_deg`` (the paper's "contraction angle" read as the half angle), so its
    length is (r_in - r_out) / tan(angle).  The nozzle outlet is at x = 0, the jet runs along
    +x, the target wall is at x = ``spray_distance_m`` and gravity is -z, along the wall.
    """

    aggregate_mm: str = setting(
        "15",
        "aggregate size: a single size (15) or a class (5-11), a diameter unless aggregate_size_is = radius",
        "mm",
        allowed="a size or class within 2 .. 50 mm (diameter)",
        group=G_DESIGN,
    )
    spray_distance_m: float = setting(1.0, "nozzle outlet to the target wall", "m", 0.1, 3.0, group=G_DESIGN)
    contraction_angle_deg: float = setting(
        6.0,
        "the nozzle cone's half angle (the paper's contraction angle)",
        "deg",
        1.0,
        30.0,
        allowed="1.0 .. 30.0 deg (half angle)",
        group=G_DESIGN,
    )
    spray_angle_deg: float = setting(
        90.0, "angle between the jet axis and the wall", "deg", 30.0, 90.0, group=G_DESIGN
    )
    speed_m_s: float = setting(
        20.0, "launch speed of the mix along the axis (Table 4)", "m/s", 1.0, 100.0, group=G_DESIGN
    )
    aggregate_size_is: str = setting(
        "diameter", "how aggregate_mm is read", allowed="diameter or radius", group=G_MIX
    )
    mortar_radius_mm: tuple = setting(
        (2.0, 3.0),
        "mortar ball radii, uniform between min and max",
        "mm",
        allowed="0.5 <= min <= max <= 10 mm",
        group=G_MIX,
    )
    mortar_fraction: float = setting(0.4, "mortar's share of the solids' volume", "", 0.0, 1.0, group=G_MIX)
    porosity: float = setting(
        0.2, "the batch's porosity: the solids fill 1 - porosity of its volume", "", 0.0, 0.6, group=G_MIX
    )
    mortar_density: float = setting(
        1500.0, "mortar ball density (Table 4)", "kg/m^3", 100.0, 10000.0, group=G_MIX
    )
    aggregate_density: float = setting(
        2500.0, "aggregate density (Table 4)", "kg/m^3", 100.0, 10000.0, group=G_MIX
    )
    local_damping: float = setting(
        0.7, "PFC local damping while the mix relaxes (Table 4)", "", 0.0, 0.99, group=G_DAMP
    )
    spray_local_damping: float = setting(
        0.0,
        "PFC local damping of mortar and aggregate once the jet is launched "
        "(docs/physics.md §3: in flight it brakes bonded clusters)",
        "",
        0.0,
        0.99,
        group=G_DAMP,
    )
    rest_local_damping: float = setting(
        0.0,
        "> 0: every particle carries this local damping from settle_s after "
        "the arrival on (0.7 = Table 4); 0: off",
        "",
        0.0,
        0.99,
        group=G_DAMP,
    )
    deposit_local_damping: float = setting(
        0.7,
        "local damping of the deposit's (stuck) particles only, where PFC's "
        "local damping is Galilean-valid: at rest on the wall (Table 4's 0.7); "
        "0: off",
        "",
        0.0,
        0.99,
        group=G_DAMP,
    )
    deposit_damping_delay_s: float = setting(
        0.002, "... once stuck at every check for this long (a bounce is not)", "s", 0.0, 0.1, group=G_DAMP
    )
    deposit_layer_m: float = setting(
        0.1,
        "... and within this distance of the wall (a rope reaching out is not)",
        "m",
        0.001,
        10.0,
        group=G_DAMP,
    )
    feed_deposit_damping: bool = setting(
        True,
        "continuous: the deposit damping acts while the feed lasts too (false: only with sleeping on, as "
        "before 2026-12-24; undamped, a growing heap sags and falls)",
        allowed="true or false",
        group=G_DAMP,
    )
    sleep_speed_m_s: float = setting(
        0.0,
        "> 0: a deposit particle stuck for deposit_damping_delay_s within deposit_layer_m of "
        "the wall and slower than this sleeps (not integrated, no forces among sleepers; "
        "contact/sleep.py), during the feed too; 0: off",
        "m/s",
        0.0,
        1.0,
        group=G_DAMP,
    )
    wake_speed_m_s: float = setting(
        0.1, "... a sleeper touched faster than this wakes", "m/s", 0.001, 10.0, group=G_DAMP
    )
    sleep_force_ratio: float = setting(
        0.0,
        "> 0: ... and only while its unbalanced force (the last step's, before damping) is below this "
        "share of its weight: a slow particle that is still sagging (local damping slows it to 0.3 g) "
        "stays awake; 0: speed alone",
        "",
        0.0,
        10.0,
        group=G_DAMP,
    )
    sleep_audit_every: int = setting(
        0,
        "> 0: every this many stuck checks (of 2000 steps) every sleeper wakes, to be judged again at "
        "the next check (a sleeper does not feel the load that grows on it); 0: never",
        "checks",
        0,
        1000,
        group=G_DAMP,
    )
    relax_cycles: int = setting(
        2000, "relaxation cycles (the paper's about 2000)", "cycles", 0, 100000, group=G_DAMP
    )
    relax_zero_every: int = setting(
        25,
        "velocities zeroed every this many cycles while relaxing (paper: 5, at PFC's "
        "time step; at ours 5 converges far slower)",
        "cycles",
        1,
        1000,
        group=G_DAMP,
    )
    relax_max_overlap: float = setting(
        0.05,
        "relaxation goes on until no overlap exceeds this share of the smaller "
        "radius (at most 5 x relax_cycles)",
        "",
        0.001,
        1.0,
        allowed="0.001 .. 1.0 (overlap / smaller radius)",
        group=G_DAMP,
    )
    pipe_radius_mm: float = setting(
        32.5, "inlet pipe radius", "mm", allowed="> outlet_radius_mm and <= 200 mm", group=G_NOZZLE
    )
    outlet_radius_mm: float = setting(25.0, "nozzle outlet radius", "mm", 5.0, 100.0, group=G_NOZZLE)
    batch_length_m: float = setting(
        0.10,
        "length of pipe the sprayed batch fills at the nominal porosity",
        "m",
        0.005,
        2.0,
        group=G_NOZZLE,
    )
    spray_mode: str = setting(
        "batch",
        "batch (one batch of batch_length_m sprayed) or continuous (the relaxed batch fed again and again at "
        "feed_rate_kg_s until spray_mass_kg is sprayed, so that a layer grows; feed.py)",
        allowed="batch or continuous",
        group=G_NOZZLE,
    )
    feed_rate_kg_s: float = setting(
        3.0,
        "continuous: the mass flow fed at the inlet (a wet-mix pump gives about 3 kg/s)",
        "kg/s",
        0.01,
        1000.0,
        group=G_NOZZLE,
    )
    spray_mass_kg: float = setting(
        2.5,
        "continuous: the mass sprayed (whole batches; 2-3 kg build a layer of 2-3 stones over the spot)",
        "kg",
        0.001,
        100.0,
        group=G_NOZZLE,
    )
    feed_clear_fraction: float = setting(
        0.02,
        "continuous: a copy waits while earlier copies fill the stretch of pipe it enters; once "
        "what lies there is at most this share of a batch's mass (a few jammed stones), it is "
        "taken out, counted as never having left the nozzle, and the copy enters; 0: wait until "
        "the stretch is empty",
        "",
        0.0,
        0.2,
        group=G_NOZZLE,
    )
    feed_wait: str = setting(
        "pipe",
        "continuous: where an earlier copy makes the next one wait: 'pipe', the stretch of pipe the copy "
        "enters (a plug the cone holds is then hit at the launch speed), or 'nozzle', the whole nozzle "
        "(pipe and cone: the copy enters once the earlier ones have left the outlet)",
        allowed="pipe or nozzle",
        group=G_NOZZLE,
    )
    place_solid_fraction: float = setting(
        0.5,
        "solids' share of the pipe length the balls are placed in (random balls cannot pack at 80 %)",
        "",
        0.1,
        0.8,
        group=G_NOZZLE,
    )
    bond_in_nozzle: bool = setting(
        False,
        "bonds form inside the nozzle too (by default only after the outlet)",
        allowed="true or false",
        group=G_NOZZLE,
    )
    nozzle_friction: float = setting(
        -1.0,
        "friction coefficient of mortar and aggregate on the nozzle (pipe and cone, paste-lubricated steel; "
        "not scaled by friction_scale); -1: the wall's Table 6 friction (aggregate 0.3, mortar 0.1) x "
        "friction_scale",
        "",
        -1.0,
        1.0,
        allowed="-1 (the wall's, scaled) or 0 .. 1",
        group=G_NOZZLE,
    )
    stiffness_unit: str = setting(
        "kN/m",
        "how Table 6's unit-less stiffnesses are read (config.py)",
        allowed="N/m, kN/m or MN/m",
        group=G_TABLE,
    )
    strength_unit: str = setting(
        "Pa", "how Table 6's unit-less bond strengths are read", allowed="Pa, kPa or MPa", group=G_TABLE
    )
    bond_rupture_stretch: float = setting(
        0.0,
        "rupture stretch delta_b / R_min of every bond of Table 6: the bond's stiffness follows from its "
        "strength, k_n = sigma_c / delta_b (plausible 0.05 .. 1; paste or liquid bridges part at 0.1-0.5 R), "
        "and its moment arm ends at the contact point; 0: Table 6's bond stiffness as read",
        "",
        0.0,
        10.0,
        allowed="0 (Table 6's stiffness) .. 10 (delta_b / R_min)",
        group=G_BOND,
    )
    bond_max_gap: float = setting(
        0.0,
        "a bond breaks when its surfaces are farther apart than this share of R_min, whatever its "
        "force; 0: no limit",
        "",
        0.0,
        10.0,
        allowed="0 (no limit) .. 10 (gap / R_min)",
        group=G_BOND,
    )
    bond_yield: bool = setting(
        False,
        "paste bonds yield instead of breaking: a bond whose stress reaches its strength is held there, "
        "perfectly plastic (a Bingham paste flows at its yield stress without parting), and breaks only when "
        "its surfaces part beyond bond_max_gap, which must then be > 0",
        allowed="true or false (true needs bond_max_gap > 0)",
        group=G_BOND,
    )
    bond_formation: str = setting(
        "contact",
        "when bonds form: contact (on every contact past the outlet, in flight too: the paper's model "
        "as first built), impact (only in a contact pressed to bond_impact_overlap against the wall or a "
        "particle already bonded to it, never between two particles in flight), generation (the relaxed "
        "batch's touching pairs bonded once at launch, as PFC's bond gap; wall contacts bond as they form)",
        allowed="contact, impact or generation",
        group=G_BOND,
    )
    bond_impact_overlap: float = setting(
        0.02,
        "impact: the overlap, as a share of R_min, a contact needs before it bonds (a pressed contact, not a "
        "touch)",
        "",
        0.0,
        0.5,
        group=G_BOND,
    )
    bond_moment_factor: float = setting(
        -1.0,
        "moment contribution factor of every bond of Table 6 (PFC's beta-bar in the peak stresses, 0 .. 1): "
        "0 lets a bond fail by its normal and shear forces only, as a liquid or paste bridge carries no "
        "bending; -1: the engine's 1 (the full Potyondy-Cundall moment)",
        "",
        -1.0,
        1.0,
        allowed="-1 (1, the full moment) or 0 .. 1",
        group=G_BOND,
    )
    paste_damping_ratio: float = setting(
        -1.0,
        "normal critical damping ratio of every contact with paste (mortar-mortar, aggregate-mortar, "
        "mortar-wall): fresh mortar lumps barely bounce (0.8: restitution 0.014; Table 6's 0.5: 0.16); "
        "-1: Table 6's ratios (x damping_scale)",
        "",
        -1.0,
        0.99,
        allowed="-1 (Table 6) or 0 .. 0.99",
        group=G_BOND,
    )
    aggregate_wall_damping_ratio: float = setting(
        -1.0,
        "normal critical damping ratio of a stone on the bare wall (the first layer's bounce; Table 6's 0.3: "
        "restitution 0.37); -1: Table 6's ratio (x damping_scale)",
        "",
        -1.0,
        0.99,
        allowed="-1 (Table 6) or 0 .. 0.99",
        group=G_BOND,
    )
    paste_friction: float = setting(
        -1.0,
        "friction coefficient of every pair with mortar (mortar-mortar, aggregate-mortar, mortar-wall; not "
        "the nozzle), not scaled by friction_scale; -1: Table 6's (0.1-0.2) x friction_scale",
        "",
        -1.0,
        1.0,
        allowed="-1 (Table 6) or 0 .. 1",
        group=G_BOND,
    )
    aggregate_friction: float = setting(
        -1.0,
        "friction coefficient of stone on stone and stone on the target wall (not the nozzle), not scaled by "
        "friction_scale; -1: Table 6's 0.3 x friction_scale",
        "",
        -1.0,
        1.0,
        allowed="-1 (Table 6) or 0 .. 1",
        group=G_BOND,
    )
    aggregate_damping_ratio: float = setting(
        -1.0,
        "normal critical damping ratio of stone on stone (aggregate-aggregate; Table 6's 0.3: restitution "
        "0.37; stones in fresh shotcrete meet through a paste film); -1: Table 6's ratio (x damping_scale)",
        "",
        -1.0,
        0.99,
        allowed="-1 (Table 6) or 0 .. 0.99",
        group=G_BOND,
    )
    paste_plastic_ratio: float = setting(
        1.0,
        "unloading over loading stiffness of every contact with paste (mortar-mortar, aggregate-mortar, "
        "mortar-wall): the Walton-Braun plastic spring (contact/plastic.py), a dent the paste keeps, "
        "restitution 1/sqrt(ratio) before damping; the time step shrinks with sqrt(ratio) where these "
        "pairs set it; 1: the linear elastic spring",
        "",
        1.0,
        100.0,
        group=G_BOND,
    )
    paste_viscosity_pa_s: float = setting(
        0.0,
        "plastic viscosity of the paste: a Stokes drag 3 pi eta d* on the relative surface velocity of every "
        "contact with paste (mortar-mortar, aggregate-mortar, mortar-wall; not the nozzle; "
        "contact/viscous.py), so a stone ploughing into the layer loses its energy to the paste "
        "instead of springs; wet-mix shotcrete 10-100 Pa s; 0: off",
        "Pa s",
        0.0,
        1000.0,
        group=G_BOND,
    )
    bond_viscosity: bool = setting(
        False,
        "the paste viscosity acts across the paste's bonds too, while their pieces are apart (the paste "
        "bridge is as viscous as the paste; with bond_yield a Bingham element that flows at its "
        "strength plus paste_viscosity_pa_s times the rate; contact/viscous.py paste_drag)",
        allowed="true or false (true needs paste_viscosity_pa_s > 0)",
        group=G_BOND,
    )
    bond_hinge: bool = setting(
        False,
        "the paste's bonds carry no moment: the pieces turn about each other freely and a bond holds by its "
        "normal and shear forces alone, as a liquid or paste bridge does (contact/parallel_bond.py, Hinge); "
        "false: Potyondy and Cundall's bond, which resists turning",
        allowed="true or false",
        group=G_BOND,
    )
    bond_mature_ms: float = setting(
        0.0,
        "time a paste bond takes to reach its strength: a bond is born weak and its tensile strength and "
        "cohesion grow in proportion to its age, to full at this time, the paste's adhesion building up "
        "while the pieces stay pressed together (contact/bonds.py, Maturing); a stone that bounces off "
        "sooner is held by a share of it only; needs bond_yield; 0: full strength at once",
        "ms",
        0.0,
        1000.0,
        group=G_BOND,
    )
    dashpot_no_tension: bool = setting(
        False,
        "the contacts' normal dashpots never pull (PFC dashpot mode 1): the total normal force is clipped "
        "at zero, so a strongly damped contact does not glue on separation",
        allowed="true or false",
        group=G_BOND,
    )
    settle_s: float = setting(
        0.05, "simulated time after the arrival before the rest rule is checked", "s", 0.0, 5.0, group=G_RUN
    )
    rest_speed_m_s: float = setting(
        0.5,
        "the deposit is at rest when its mass-weighted median speed is below this",
        "m/s",
        0.0,
        10.0,
        group=G_RUN,
    )
    rest_com_speed_m_s: float = setting(
        0.05, "... and its centre of mass moves slower than this (no sliding)", "m/s", 0.0, 10.0, group=G_RUN
    )
    late_speed_m_s: float = setting(
        5.0,
        "particles flying towards the wall slower than this are not waited for (late, measure.py) ...",
        "m/s",
        0.0,
        100.0,
        allowed="0.0 .. 100.0 m/s (0: wait for every particle in flight)",
        group=G_RUN,
    )
    late_max_fraction: float = setting(
        0.05,
        "... while their mass is at most this share of the batch",
        "",
        0.0,
        1.0,
        allowed="0.0 .. 1.0 (of the batch mass; 0: wait for every particle in flight)",
        group=G_RUN,
    )
    stop_rule: str = setting(
        "rest",
        "when a run stops: rest (the deposit at rest: arrival, settle_s, deposit_at_rest), or bracket (the "
        "answers cannot move: the rebound's bracket at most stop_bracket_pp wide, the range settled, nothing "
        "sliding; stop_rules.Bracket), either capped by max_time_s",
        allowed="rest or bracket",
        group=G_RUN,
    )
    stop_bracket_pp: float = setting(
        0.2, "bracket: the widest the rebound's bracket may be at the stop", "pp", 0.0, 100.0, group=G_RUN
    )
    stop_cap_s: float = setting(
        0.15,
        "bracket: the run stops this long after the arrival whatever the bracket",
        "s",
        0.0,
        10.0,
        group=G_RUN,
    )
    max_time_s: float = setting(1.0, "simulated time at most", "s", 0.01, 100.0, group=G_RUN)
    dt_safety: float = setting(
        0.5, "time step as a share of the critical estimate", "", 0.01, 1.0, group=G_RUN
    )
    range_mass_fraction: float = setting(
        0.95,
        "the spray range is the diameter of the circle holding this share of the deposited mass",
        "",
        0.5,
        1.0,
        group=G_RUN,
    )
    bond_strength_scale: float = setting(
        1.0,
        "x every parallel-bond tensile strength and cohesion",
        "",
        1e-3,
        1e6,
        allowed="0.001 .. 1000000.0 (x Table 6 strengths)",
        group=G_SCALE,
    )
    friction_scale: float = setting(
        1.0,
        "x every friction coefficient (particle-particle and -wall)",
        "",
        0.0,
        10.0,
        allowed="0.0 .. 10.0 (x Table 6 friction)",
        group=G_SCALE,
    )
    damping_scale: float = setting(
        1.0,
        "x every critical damping ratio (capped at 0.99)",
        "",
        0.0,
        1.98,
        allowed="0.0 .. 1.98 (x Table 6 damping ratios; 0.5 x 1.98 = 0.99)",
        group=G_SCALE,
    )
    air_jet_speed_m_s: float = setting(
        0.0,
        "carrier air exit speed u0 (effects/air_jet.py); 0: no air jet",
        "m/s",
        0.0,
        300.0,
        allowed="0.0 .. 300.0 m/s (0: no air jet)",
        group=G_EFFECT,
    )
    air_jet_core_B: float = setting(
        5.8,
        "decay constant B of the air jet's centreline speed u_c = u0 B D / x (Pope 2000, section 5.1)",
        "",
        3.0,
        10.0,
        allowed="3.0 .. 10.0 (Pope 2000: 5.8)",
        group=G_EFFECT,
    )
    air_jet_spread: float = setting(
        0.094,
        "spreading rate S of the air jet's half width r_1/2 = S x (Pope 2000, section 5.1)",
        "",
        0.05,
        0.2,
        allowed="0.05 .. 0.2 (r_1/2 per distance; Pope 2000: 0.094)",
        group=G_EFFECT,
    )
    air_drag_still: bool = setting(
        False, "with no air jet, drag against still air", allowed="true or false", group=G_EFFECT
    )
    rolling_friction: float = setting(
        0.0,
        "rolling resistance mu_r (CDT) of the particle-particle and -wall pairs",
        "",
        0.0,
        1.0,
        allowed="0.0 .. 1.0 (rolling resistance mu_r)",
        group=G_EFFECT,
    )
    cushion_wall_bond_scale: float = setting(
        1.0,
        "x mortar-wall bond strengths (bare wall against fresh layer)",
        "",
        0.0,
        100.0,
        allowed="0.0 .. 100.0 (x Table 6 mortar-wall bond strengths)",
        group=G_EFFECT,
    )
    itz_bond_scale: float = setting(
        1.0,
        "x aggregate-mortar bond strengths (a weak interfacial transition zone)",
        "",
        0.0,
        100.0,
        allowed="0.0 .. 100.0 (x Table 6 aggregate-mortar bond strengths)",
        group=G_EFFECT,
    )
    bond_zone_fraction: float = setting(
        1.0,
        "bonds form only in this last share of the spray distance before the "
        "wall (1: anywhere past the outlet)",
        "",
        0.01,
        1.0,
        allowed="0.01 .. 1.0 (share of the spray distance before the wall where bonds "
        "may form; 1 = anywhere past the outlet)",
        group=G_EFFECT,
    )
    cushion_wall_damping_scale: float = setting(
        1.0,
        "x particle-wall damping ratios (capped at 0.99)",
        "",
        0.0,
        1.98,
        allowed="0.0 .. 1.98 (x Table 6 particle-wall damping; 0.5 x 1.98 = 0.99)",
        group=G_EFFECT,
    )
    angle_speed_coeff_per_deg: float = setting(
        0.0,
        "k of the exit speed speed_m_s (1 + k (angle - angle_ref_deg))",
        "1/deg",
        -0.2,
        0.2,
        allowed="-0.2 .. 0.2 per deg",
        group=G_EFFECT,
    )
    angle_ref_deg: float = setting(
        6.0, "contraction angle at which the exit speed is speed_m_s", "deg", 1.0, 30.0, group=G_EFFECT
    )
    angle_divergence_coeff: float = setting(
        0.0,
        "divergence half angle of the launch directions = coeff x contraction angle",
        "",
        0.0,
        3.0,
        allowed="0.0 .. 3.0 (divergence half angle / contraction angle)",
        group=G_EFFECT,
    )

    # ----------------------------------------------------------------- derived
    @property
    def exit_speed_m_s(self) -> float:
        """Axial launch speed [m/s]: speed_m_s (1 + k (contraction angle - angle_ref_deg))."""
        return self.speed_m_s * (
            1.0 + self.angle_speed_coeff_per_deg * (self.contraction_angle_deg - self.angle_ref_deg)
        )

    @property
    def divergence_half_angle_deg(self) -> float:
        """Half angle [deg] of the launch directions' cone: coeff x contraction angle."""
        return self.angle_divergence_coeff * self.contraction_angle_deg

    @property
    def aggregate_range_mm(self) -> tuple[float, float]:
        """(min, max) aggregate *diameter* [mm]."""
        a, b = parse_size(self.aggregate_mm)
        if self.aggregate_size_is == "radius":
            a, b = 2 * a, 2 * b
        return a, b

    @property
    def cone_length_m(self) -> float:
        r_in, r_out = self.pipe_radius_mm / 1e3, self.outlet_radius_mm / 1e3
        return (r_in - r_out) / math.tan(math.radians(self.contraction_angle_deg))

    def validate(self) -> SprayConfig:
        """Every setting within its declared range, and the relations between settings;
        raises a :class:`SettingError` naming the first that is not."""
        parse_size(self.aggregate_mm)
        if self.aggregate_size_is not in ("diameter", "radius"):
            raise SettingError("aggregate_size_is", self.aggregate_size_is, "diameter or radius")
        lo, hi = self.aggregate_range_mm
        if not (2.0 <= lo <= hi <= 50.0):
            raise SettingError("aggregate_mm", self.aggregate_mm, "aggregate diameters within 2 .. 50 mm")
        m0, m1 = self.mortar_radius_mm
        if not (0.5 <= m0 <= m1 <= 10.0):
            raise SettingError("mortar_radius_mm", self.mortar_radius_mm, "0.5 <= min <= max <= 10 mm")
        for f in fields(self):
            md = f.metadata
            v = getattr(self, f.name)
            if md.get("lo") is not None:
                if not (
                    isinstance(v, (int, float)) and not isinstance(v, bool) and md["lo"] <= v <= md["hi"]
                ):
                    raise SettingError(f.name, v, _allowed(f))
            elif isinstance(f.default, bool) and not isinstance(v, bool):
                raise SettingError(f.name, v, "true or false")
        if not (self.outlet_radius_mm < self.pipe_radius_mm <= 200.0):
            raise SettingError(
                "pipe_radius_mm",
                self.pipe_radius_mm,
                f"> outlet_radius_mm = {self.outlet_radius_mm} and <= 200 mm",
            )
        if 2 * hi / 1e3 > self.outlet_radius_mm * 2 / 1e3:
            raise SettingError(
                "aggregate_mm",
                self.aggregate_mm,
                f"aggregate smaller than the {2 * self.outlet_radius_mm} mm outlet",
            )
        if not (1.0 <= self.exit_speed_m_s <= 100.0):
            raise SettingError(
                "angle_speed_coeff_per_deg",
                self.angle_speed_coeff_per_deg,
                "a value giving an exit speed within 1 .. 100 m/s",
                f"gives {self.exit_speed_m_s:.4g} m/s at {self.contraction_angle_deg} deg",
            )
        if not (self.divergence_half_angle_deg <= 45.0):
            raise SettingError(
                "angle_divergence_coeff",
                self.angle_divergence_coeff,
                "a value giving a divergence half angle <= 45 deg",
                f"gives {self.divergence_half_angle_deg:.4g} deg",
            )
        from ..config import STIFFNESS_UNITS, STRENGTH_UNITS

        for name in (
            "paste_damping_ratio",
            "aggregate_wall_damping_ratio",
            "aggregate_damping_ratio",
            "bond_moment_factor",
            "nozzle_friction",
            "paste_friction",
            "aggregate_friction",
        ):
            v = getattr(self, name)
            if not (v == -1.0 or v >= 0.0):  # the declared range gives the top
                raise SettingError(name, v, _allowed(next(f for f in fields(self) if f.name == name)))
        if self.spray_mode not in ("batch", "continuous"):
            raise SettingError("spray_mode", self.spray_mode, "batch or continuous")
        if self.feed_wait not in ("pipe", "nozzle"):
            raise SettingError("feed_wait", self.feed_wait, "pipe or nozzle")
        if self.stop_rule not in ("rest", "bracket"):
            raise SettingError("stop_rule", self.stop_rule, "rest or bracket")
        if self.bond_formation not in BOND_FORMATIONS:
            raise SettingError(
                "bond_formation",
                self.bond_formation,
                " or ".join(BOND_FORMATIONS),
                did_you_mean(str(self.bond_formation), BOND_FORMATIONS),
            )
        if self.bond_yield and not self.bond_max_gap > 0.0:
            raise SettingError(
                "bond_max_gap",
                self.bond_max_gap,
                "> 0 (up to 10) while bond_yield is true: a yielding bond breaks only at its maximum gap",
            )
        if self.bond_mature_ms > 0.0 and not self.bond_yield:
            raise SettingError(
                "bond_mature_ms",
                self.bond_mature_ms,
                "0 while bond_yield is false: a maturing bond must yield (a young brittle bond would break "
                "at its first load and never form again while its pieces touch)",
            )
        if self.bond_viscosity and not self.paste_viscosity_pa_s > 0.0:
            raise SettingError(
                "paste_viscosity_pa_s",
                self.paste_viscosity_pa_s,
                "> 0 (up to 1000) while bond_viscosity is true: the bonds carry the paste's viscosity",
            )
        if self.sleep_speed_m_s > 0.0 and self.deposit_local_damping <= 0.0:
            raise SettingError(
                "sleep_speed_m_s",
                self.sleep_speed_m_s,
                "0 while deposit_local_damping is 0 (a sleeper is a damped deposit particle at rest)",
            )
        if self.stiffness_unit not in STIFFNESS_UNITS:
            raise SettingError("stiffness_unit", self.stiffness_unit, " or ".join(STIFFNESS_UNITS))
        if self.strength_unit not in STRENGTH_UNITS:
            raise SettingError("strength_unit", self.strength_unit, " or ".join(STRENGTH_UNITS))
        return self

    def with_settings(self, pairs: dict) -> SprayConfig:
        """A copy with settings changed from strings or values (``--set key=value``)."""
        names = {f.name: f for f in fields(self)}
        changes = {}
        for key, raw in pairs.items():
            if key not in names:
                raise SettingError(key, raw, "a scene setting: " + ", ".join(names), did_you_mean(key, names))
            current = getattr(self, key)
            changes[key] = _coerce(key, raw, current)
        return dataclasses.replace(self, **changes).validate()

    @classmethod
    def from_dict(cls, d: dict) -> SprayConfig:
        """The settings of an ``as_dict`` (a stored run's, a ``settings.json``): the derived
        keys it also holds are skipped, lists become tuples where the setting is one."""
        names = {f.name: f for f in fields(cls)}
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names})

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["mortar_radius_mm"] = list(self.mortar_radius_mm)
        d["cone_length_m"] = self.cone_length_m
        d["aggregate_diameter_range_mm"] = list(self.aggregate_range_mm)
        return d


def _allowed(f) -> str:
    """A setting's allowed values in words (its declaration's, else ``lo .. hi unit``)."""
    md = f.metadata
    return md["allowed"] or f"{md['lo']} .. {md['hi']} {md['unit']}".strip()


def settings_markdown() -> str:
    """``docs/settings.md``: every setting of :class:`SprayConfig` with its unit, allowed
    values, default and meaning, by group, and the presets."""
    lines = [
        "# Scene settings",
        "",
        "Every setting of the spraying scene (`SprayConfig`, `taichi_shotcrete/shotcrete/settings.py`), as "
        "`--set key=value` takes it. Generated by `python3 -m taichi_shotcrete.shotcrete.settings_page > "
        "docs/settings.md` from the "
        "settings' declarations, which `validate` checks too; a test keeps this page in step with the code.",
        "",
    ]
    group = None
    for f in fields(SprayConfig):
        md = f.metadata
        if md["group"] != group:
            group = md["group"]
            lines += ([""] if lines[-1] else []) + [
                f"## {group[0].upper()}{group[1:]}",
                "",
                "| setting | unit | allowed | default | meaning |",
                "|---|---|---|---|---|",
            ]
        d = f.default
        shown = (
            ("true" if d else "false")
            if isinstance(d, bool)
            else ",".join(f"{x:g}" for x in d)
            if isinstance(d, tuple)
            else f"{d:g}"
            if isinstance(d, float)
            else str(d)
        )
        lines.append(f"| `{f.name}` | {md['unit'] or '-'} | {_allowed(f)} | `{shown}` | {md['doc']} |")
    lines += [
        "",
        "## Presets",
        "",
        "`--quick` selects the quick preset (tests and first tries); without it the default preset runs.",
        "",
        "| preset | settings changed from the defaults |",
        "|---|---|",
    ]
    for name, ch in PRESETS.items():
        lines.append(f"| `{name}` | " + (", ".join(f"`{k}={v}`" for k, v in ch.items()) or "none") + " |")
    return "\n".join(lines) + "\n"


def parse_size(text) -> tuple[float, float]:
    """'15' -> (15, 15); '5-11' -> (5, 11)."""
    s = str(text).replace("~", "-").strip()
    try:
        parts = [float(p) for p in s.split("-")] if "-" in s[1:] else [float(s)]
    except ValueError:
        raise SettingError("aggregate_mm", text, "a size such as 15 or a class such as 5-11 [mm]") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not (0 < parts[0] <= parts[1]):
        raise SettingError("aggregate_mm", text, "a size such as 15 or a class such as 5-11 [mm]")
    return parts[0], parts[1]


def _coerce(key: str, raw, current):
    if not isinstance(raw, str):
        return raw
    try:
        if isinstance(current, bool):
            if raw.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return raw.lower() in ("true", "1")
        if isinstance(current, int):
            return int(raw)
        if isinstance(current, float):
            return float(raw)
        if isinstance(current, tuple):
            return tuple(float(p) for p in raw.split(","))
    except ValueError:
        raise SettingError(key, raw, f"a value of the type of its default ({current!r})") from None
    return raw


PRESETS = {
    # what results are quoted at
    "default": {},
    # small batch for tests and first tries: the 8 quick field groups x 2 seeds in minutes
    "quick": {
        "batch_length_m": 0.025,
        "relax_cycles": 1500,
        "settle_s": 0.02,
        "dt_safety": 0.5,
        "max_time_s": 0.5,
    },
}


def preset(name: str) -> SprayConfig:
    if name not in PRESETS:
        raise SettingError("preset", name, " or ".join(PRESETS), did_you_mean(name, PRESETS))
    return SprayConfig().with_settings(PRESETS[name])
