"""Drive mptrack's Controller against its Plant in a Python loop, replan mid-run, and plot.

    python examples/python/closed_loop.py [--scenario FILE] [--out closed_loop.png]

The loop is the one `mptrack run` runs (measure, step the controller, advance the plant
under a zero-order hold of the command), on the built-in evasive lane change unless a
scenario file is given. At t = 6 s the planner "publishes" a new reference: the same plan
shifted 0.5 m to the left; the controller takes it at its next optimizer instant. The
figure (path, lateral position, steering) is written with matplotlib's Agg backend, so it
runs without a display.
"""

import argparse
import math
from typing import Dict, List

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mptrack  # noqa: E402

REPLAN_AT = 6.0  # [s]
SHIFT = 0.5  # lateral shift of the new reference [m]


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--scenario", default=None, help="scenario TOML (default: built-in)")
    ap.add_argument("--out", default="closed_loop.png", help="PNG file to write")
    a = ap.parse_args()

    sc = mptrack.load_scenario(a.scenario)
    ref = sc["reference"]  # (K, 7): t, s, y, theta, delta, v, alpha
    ctl = mptrack.Controller(a.scenario, previous_inputs=sc["previous_inputs"])
    ctl.set_reference(ref)
    plant = mptrack.Plant(a.scenario, initial_state=sc["initial_state"], seed=sc["seed"])

    shifted = ref.copy()
    shifted[:, 2] += SHIFT
    dt, t0 = ctl.dt, sc["t0"]
    steps = math.floor(sc["duration"] / dt + 1e-9)
    ts: List[float] = []
    xs: List[np.ndarray] = []
    noms: List[np.ndarray] = []
    cmds: List[np.ndarray] = []
    statuses: Dict[mptrack.StepStatus, int] = {}
    replanned = False
    for k in range(steps):
        tk = t0 + k * dt
        if not replanned and tk >= t0 + REPLAN_AT:
            ctl.set_reference(shifted)
            replanned = True
        out = ctl.step(tk, plant.measure())
        statuses[out.status] = statuses.get(out.status, 0) + 1
        ts.append(tk)
        xs.append(plant.state)
        noms.append(out.nominal)
        cmds.append(out.command)
        plant.step(out.command, dt)
    t, x, nom, cmd = np.array(ts), np.array(xs), np.array(noms), np.array(cmds)
    assert np.all(np.isfinite(cmd)), "a non-finite command"

    y_ref = np.where(t >= t0 + REPLAN_AT, np.interp(t, shifted[:, 0], shifted[:, 2]),
                     np.interp(t, ref[:, 0], ref[:, 2]))
    err = x[:, 1] - y_ref
    counts = ", ".join(f"{s} {n}" for s, n in statuses.items())
    print(f"{steps} steps of {dt} s; statuses: {counts}")
    print(f"lateral error vs the reference in force: RMS {np.sqrt(np.mean(err**2)):.4f} m, "
          f"max {np.abs(err).max():.4f} m; final {err[-1]:+.4f} m")

    fig, ax = plt.subplots(3, 1, figsize=(8, 9))
    ax[0].plot(ref[:, 1], ref[:, 2], "k--", lw=1, label="reference")
    ax[0].plot(shifted[:, 1], shifted[:, 2], ":", color="grey", lw=1, label="replanned reference")
    ax[0].plot(nom[:, 0], nom[:, 1], label="nominal")
    ax[0].plot(x[:, 0], x[:, 1], "-.", label="actual")
    ax[0].set(xlabel="s [m]", ylabel="y [m]", title="Path", xlim=(x[0, 0], x[-1, 0]))
    ax[1].plot(t, y_ref, "k--", lw=1, label="reference in force")
    ax[1].plot(t, x[:, 1], label="actual")
    ax[1].axvline(t0 + REPLAN_AT, color="grey", lw=0.8)
    ax[1].set(xlabel="t [s]", ylabel="y [m]", title="Lateral position (replan at the line)")
    ax[2].plot(t, cmd[:, 0], label="delta_in")
    ax[2].set(xlabel="t [s]", ylabel="[rad]", title="Steering command")
    for a_ in ax:
        a_.legend(loc="best", fontsize=8)
        a_.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
