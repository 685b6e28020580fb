"""map.png: the prior, the final Voronoi regions, the flown paths, detections and truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLOURS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan"]


def plot_map(result, report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene, agents = result.scene, result.agents
    g = scene.grid
    fig, ax = plt.subplots(figsize=(9, 9 * g.height_m / g.width_m + 1.2), dpi=110)
    ax.imshow(scene.prior, origin="lower", extent=(0, g.width_m, 0, g.height_m),
              cmap="Greys", alpha=0.75)
    finals = {a.cfg.vehicle_id: np.array(a.record.samples[-1][1:]) for a in agents
              if a.record.samples}
    if len(finals) > 1:
        xs, ys = g.centres
        ids = sorted(finals)
        d = np.stack([np.hypot(xs - finals[k][0], ys - finals[k][1]) for k in ids])
        owner = np.argmin(d, axis=0)
        ax.contour(xs[0], ys[:, 0], owner,
                   levels=np.arange(len(ids)) + 0.5, colors="k", linewidths=1.0,
                   linestyles="dashed")
    for k, a in enumerate(agents):
        c = COLOURS[k % len(COLOURS)]
        s = np.array(a.record.samples)
        label = f"vehicle {a.cfg.vehicle_id} ({a.ap.name})"
        if len(s):
            ax.plot(s[:, 1], s[:, 2], color=c, lw=1.2, label=label)
            ax.plot(*s[0, 1:], marker="^", color=c, ms=9, mec="k")
        for d in a.record.detections:
            ax.plot(d.x_m, d.y_m, marker="o", ms=11, mfc="none", mec=c, mew=2.2)
    t = np.asarray(scene.targets_xy_m)
    if len(t):
        ax.plot(t[:, 0], t[:, 1], "x", color="crimson", ms=7, mew=2, label="true target")
    ax.plot([], [], marker="o", ms=9, mfc="none", mec="k", ls="none", label="detection")
    ax.plot([], [], "k--", lw=1, label="final Voronoi regions")
    ax.set_xlim(0, g.width_m)
    ax.set_ylim(0, g.height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{report['mission']}: found {report['targets_found']}/"
                 f"{report['targets_total']} in {report['working_time_s']:.0f} s "
                 f"(prior in grey, darker = likelier)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
