"""Which particles of the sprayed deposit sleep (``sleep_speed_m_s`` > 0; the engine's sleeping
is ``contact/sleep.py``): the scene's rule, called at every stuck check with the damped set.

* A damped deposit particle whose speed and surface spin speed (|ω| R) are below
  ``sleep_speed_m_s`` sleeps; with ``sleep_force_ratio`` > 0 only while its unbalanced force of
  the last step (``ParticleState.f_last``, before damping) is below that share of its weight
  (under the deposit damping's 0.7 a particle that lost its support falls at 0.3 g and passes
  the speed test for milliseconds).
* With ``sleep_audit_every`` N > 0, at every N-th check every sleeper wakes and none sleeps, so
  each is judged again at the next check (a sleeper does not feel the load growing on it).
"""

from __future__ import annotations

import numpy as np


def sleep_deposit(cfg, sim, mass: np.ndarray, on: np.ndarray, snap: dict, check_steps: int, g: float) -> None:
    """Put the calm (and balanced) particles of the damped set ``on`` to sleep, or wake every
    sleeper at an audit (module docstring).  ``check_steps``: steps between two stuck checks;
    ``g`` [m/s^2]: the gravity the weight is taken with."""
    if cfg.sleep_audit_every > 0 and sim.steps % (cfg.sleep_audit_every * check_steps) == 0:
        sim.wake_all()
        return
    s = cfg.sleep_speed_m_s
    n = len(on)
    v = np.linalg.norm(snap["v"][:n], axis=1)
    w = np.linalg.norm(snap["w"][:n], axis=1) * snap["r"][:n]
    calm = on & (v < s) & (w < s)  # put_to_sleep leaves out the inactive
    if cfg.sleep_force_ratio > 0.0:  # ... and at equilibrium: still sagging is not at rest
        f = np.linalg.norm(sim.state.f_last.to_numpy()[:n], axis=1)
        calm &= f < cfg.sleep_force_ratio * mass[:n] * g
    if calm.any():
        sim.put_to_sleep(np.flatnonzero(calm))
