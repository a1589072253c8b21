"""Quick-look pictures of a spray (matplotlib, no display needed): a side view of the jet
and a front view of the deposit on the wall, coloured by state."""

from __future__ import annotations

import numpy as np


def draw_state(scene, path: str, title: str = "") -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import measure

    snap = scene.sim.state.snapshot()
    cls = measure.classify(scene)
    act = snap["active"] != 0
    x, r = snap["x"], snap["r"]
    colours = np.where(cls["stuck"], "tab:green", np.where(cls["in_nozzle"], "tab:gray", "tab:red"))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
    s = (r / r.max()) ** 2 * 30
    a1.scatter(x[act, 0], x[act, 2], s=s[act], c=colours[act], linewidths=0)
    g = scene.geometry
    a1.axvline(g.spray_distance, color="k", lw=2)
    for sign in (1, -1):
        a1.plot([g.x_pipe, g.x_cone, 0.0], [sign * g.r_in, sign * g.r_in, sign * g.r_out], color="k", lw=1.5)
    a1.set_xlabel("x along the jet [m]")
    a1.set_ylabel("z (up) [m]")
    a1.set_title("side view   green: stuck  red: rebounded / in flight  grey: in nozzle")
    a1.set_aspect("equal", adjustable="datalim")
    st = cls["stuck"]
    a2.scatter(x[st, 1], x[st, 2], s=s[st] * 3, c="tab:green", linewidths=0)
    a2.set_xlabel("y [m]")
    a2.set_ylabel("z [m]")
    a2.set_title("front view of the deposit on the wall")
    a2.set_aspect("equal", adjustable="datalim")
    fig.suptitle(title or f"t = {scene.sim.time * 1e3:.1f} ms")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
