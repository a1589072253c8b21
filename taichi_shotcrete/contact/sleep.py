"""Sleeping particles: the wake rule the contact and bond loops share.

A particle at rest in a deposit may be put to sleep (``simulation.py`` ``Simulation.sleep``):
it is not integrated, and a contact or bond between two sleepers is skipped (nothing in it
moves, so nothing in it changes: the skip is exact while they sleep).  A pair of a sleeper and
an awake particle is computed as usual, so a sleeper still pushes and holds what arrives; the
sleeper's own share is dropped with it.  It wakes when an awake particle touches it (in contact
or through a bond) at a relative surface speed above the wake speed: an arriving stone or
mortar lump wakes what it hits, and what that sets moving wakes its neighbours in turn.

A sleeper feels nothing of what grows on it (its share of every pair is dropped), so it
holds whatever load comes; the scene can ask for balance before sleep (``f_last``, the last
step's force, which the simulation keeps with ``keep_force``) and wake every sleeper now and
then to judge it again (``shotcrete/deposit_sleep.py``).

The idea is the one of rigid-body engines' deactivation of bodies at rest; the rule and its
thresholds here are this project's own.
"""

import taichi as ti


@ti.func
def wake_on_touch(st: ti.template(), i, j, vrel, wake_speed):
    """Particles i and j touch with relative surface velocity ``vrel``: if one sleeps and the
    other does not, and the speed exceeds ``wake_speed`` [m/s], the sleeper wakes (in time to
    be integrated this step)."""
    if (st.asleep[i] != 0) != (st.asleep[j] != 0) and vrel.norm_sqr() > wake_speed * wake_speed:
        st.asleep[i] = 0
        st.asleep[j] = 0
