"""Turn a suite's runs into ``results.md`` and its figures."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.bench import paper_numbers
from gcs.bench.suite import SuitePlan


def _group(runs: Sequence[dict], table: str) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in runs:
        c = r["case"]
        if c["table"] == table:
            out[(c["mission"], c["planner"])].append(r["metrics"])
    return out


def _all_found(m: dict) -> bool:
    return m["targets_found"] == m["targets_total"]


def _mean_std(xs: Sequence[float]) -> str:
    if not xs:
        return "—"
    a = np.asarray(xs, dtype=float)
    return f"{a.mean():.0f} ± {a.std():.0f}" if len(a) > 1 else f"{a.mean():.0f}"


def _find_all_paths(ms: Sequence[dict]) -> list[float]:
    return [m["total_path_length_m"] for m in ms if _all_found(m)]


def _scene_label(path: str) -> str:
    return Path(path).stem


def _paper_index(path: str) -> int | None:
    """Which of the paper's scenes (0, 1, 2) a shipped mission stands in for, if any."""
    stem = Path(path).stem
    return {"scene1": 0, "scene2": 1, "scene3": 2}.get(stem)


def table_single(plan: SuitePlan, runs: Sequence[dict], oracle: dict) -> list[str]:
    g = _group(runs, "single")
    head = "| method | " + " | ".join(
        f"{_scene_label(s)}: path m [found all]" for s in plan.scenes) + " |"
    lines = [head, "|---" * (len(plan.scenes) + 1) + "|"]
    for p in plan.single:
        cells = []
        for s in plan.scenes:
            ms = g.get((s, p), [])
            ok = _find_all_paths(ms)
            cells.append(f"{_mean_std(ok)} [{len(ok)}/{len(ms)}]")
        name = f"**{p}**" if p == "lookahead" else p
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    cells = []
    for s in plan.scenes:
        b = oracle.get(("single", s), [])
        lo = [x.lower_m for x in b]
        up = [x.upper_m for x in b]
        cells.append(f"≥ {_mean_std(lo)} (tour {_mean_std(up)})")
    lines.append("| *oracle bound (knows the targets; not a method)* | " + " | ".join(cells) + " |")
    return lines


def table_ratios(plan: SuitePlan, runs: Sequence[dict]) -> list[str]:
    """Mean find-all path relative to zig-zag, ours beside the paper's."""
    g = _group(runs, "single")
    lines = ["| method | " + " | ".join(
        f"{_scene_label(s)} ours | paper" for s in plan.scenes) + " |",
        "|---" * (2 * len(plan.scenes) + 1) + "|"]
    for p in plan.single:
        cells = []
        for s in plan.scenes:
            zz = _find_all_paths(g.get((s, "zigzag"), []))
            ok = _find_all_paths(g.get((s, p), []))
            ours = f"{np.mean(ok) / np.mean(zz):.2f}" if ok and zz else "—"
            pub, k = paper_numbers.TABLE_I.get(p), _paper_index(s)
            theirs = "—"
            if pub is not None and k is not None and pub[k] is not None:
                theirs = f"{pub[k] / paper_numbers.TABLE_I['zigzag'][k]:.2f}"
            cells.append(f"{ours} | {theirs}")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return lines


def table_shares(plan: SuitePlan, runs: Sequence[dict]) -> list[str]:
    """One UAV: mean path when 50%, 80% and 100% of the targets were found, and the
    prior-rank ideal (the floor any prior-guided sweep needs, before transit)."""
    g = _group(runs, "single")
    lines = ["| method | " + " | ".join(
        f"{_scene_label(s)} 50% / 80% / 100% (m)" for s in plan.scenes) + " |",
        "|---" * (len(plan.scenes) + 1) + "|"]

    def mean_at(ms: Sequence[dict], key: str) -> str:
        xs = [m["path_at_found_share_m"][key] for m in ms]
        xs = [x for x in xs if x is not None]
        return f"{np.mean(xs):.0f}" if len(xs) == len(ms) and xs else "—"

    for p in plan.single:
        cells = []
        for s in plan.scenes:
            ms = g.get((s, p), [])
            cells.append(" / ".join(mean_at(ms, k) for k in ("0.5", "0.8", "1.0")))
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    ideal = []
    for s in plan.scenes:
        ms = g.get((s, plan.single[0]), [])
        vals = [m["prior_rank_ideal"]["path_m"] for m in ms if m.get("prior_rank_ideal")]
        ideal.append(f"{np.mean(vals):.0f} (100%)" if vals else "—")
    lines.append("| *prior-rank ideal (knows the last target's prior; a floor)* | "
                 + " | ".join(ideal) + " |")
    return lines


def table_multi(plan: SuitePlan, runs: Sequence[dict], oracle: dict) -> list[str]:
    g = _group(runs, "multi")
    lines = ["| method | scene | path of each UAV (m) | working time (s) [found all] | "
             "paper: paths | paper: time |", "|---|---|---|---|---|---|"]
    for p in plan.multi:
        for s in plan.scenes:
            k = _paper_index(s)
            ms = g.get((s, p), [])
            ok = [m for m in ms if _all_found(m)]
            per = np.array([[v["path_length_m"] for v in m["vehicles"]] for m in ok])
            paths = ", ".join(f"{x:.0f}" for x in per.mean(axis=0)) if len(ok) else "—"
            wt = _mean_std([m["working_time_s"] for m in ok])
            pub = paper_numbers.TABLE_II.get(p)
            pp, pt = ("—", "—") if pub is None or k is None else (
                ", ".join(str(x) for x in pub[k][0]), str(pub[k][1]))
            lines.append(f"| {p} | {_scene_label(s)} | {paths} | {wt} [{len(ok)}/{len(ms)}] "
                         f"| {pp} | {pt} |")
    for s in plan.scenes:
        b = oracle.get(("multi", s), [])
        if b:
            lo = _mean_std([x.lower_m for x in b])
            tl = _mean_std([x.time_lower_s for x in b])
            lines.append(f"| *oracle makespan bound* | {_scene_label(s)} | ≥ {lo} (longest) "
                         f"| ≥ {tl} | | |")
    return lines


def table_expected(plan: SuitePlan, runs: Sequence[dict]) -> list[str]:
    """Find-all expected over the truth's target draws (gcs.bench.expected): one UAV's
    path and the fleet's working time, mean ± std over the scene seeds, and relative to
    zig-zag; — where a seed's flight ended with more than the residual probability
    unfound (the number of such seeds in brackets)."""
    lines = ["| table | method | " + " | ".join(
        f"{_scene_label(s)} | / zig-zag" for s in plan.scenes) + " |",
        "|---" * (2 * len(plan.scenes) + 2) + "|"]
    for table, methods, key, label in (
            ("single", plan.single, "path_m", "1 UAV, path m"),
            ("multi", plan.multi, "time_s", f"{plan.multi_vehicles} UAVs, time s")):
        g = _group(runs, table)

        def values(s, p, g=g, key=key):
            got = [m.get("expected_find_all") for m in g.get((s, p), [])]
            return [e[key] for e in got if e and e[key] is not None], len(got)

        for p in methods:
            cells = []
            for s in plan.scenes:
                xs, n = values(s, p)
                zz, nz = values(s, "zigzag")
                if n == 0:
                    cells.append("— | —")
                    continue
                if len(xs) < n:
                    cells.append(f"— [{n - len(xs)}/{n}] | —")
                    continue
                ratio = f"{np.mean(xs) / np.mean(zz):.2f}" if zz and len(zz) == nz else "—"
                cells.append(f"{_mean_std(xs)} | {ratio}")
            name = f"**{p}**" if p == "lookahead" else p
            lines.append(f"| {label} | {name} | " + " | ".join(cells) + " |")
    return lines


def table_scale(plan: SuitePlan, runs: Sequence[dict]) -> list[str]:
    rows = sorted((r["metrics"] for r in runs if r["case"]["table"] == "scale"),
                  key=lambda m: len(m["vehicles"]))
    lines = ["| UAVs | found | max path (m) | working time (s) | step p50 (ms) | step p99 (ms) |",
             "|---|---|---|---|---|---|"]
    for m in rows:
        st = m["planner_step_ms"] or {}
        lines.append(
            f"| {len(m['vehicles'])} | {m['targets_found']}/{m['targets_total']} "
            f"| {max(v['path_length_m'] for v in m['vehicles']):.0f} "
            f"| {m['working_time_s']:.0f} | {st.get('p50', 0):.2f} | {st.get('p99', 0):.2f} |"
        )
    return lines


def success_figure(plan: SuitePlan, runs: Sequence[dict], path: Path) -> None:
    """Targets found versus path length, single UAV, one panel per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = _group(runs, "single")
    cols = min(3, len(plan.scenes))
    nrows = -(-len(plan.scenes) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5 * cols, 4 * nrows), squeeze=False)
    for ax in axes.flat[len(plan.scenes):]:
        ax.set_visible(False)
    shares = np.linspace(0, 1, 101)
    colours = dict(zip(plan.single, plt.get_cmap("tab10").colors, strict=False))
    for ax, s in zip(axes.flat, plan.scenes, strict=False):
        for p in plan.single:
            curves = []
            for m in g.get((s, p), []):
                k = m["targets_total"]
                pts = sorted(f["path_length_m"] for f in m["found"])
                reached = np.arange(1, len(pts) + 1) / max(k, 1)
                curves.append(np.interp(shares, np.r_[0, reached], np.r_[0, pts],
                                        right=np.nan))
            if curves:
                stack = np.array(curves)
                # mean over the seeds that got this far (nan where none did)
                done = np.isfinite(stack).sum(axis=0)
                mean = np.where(done > 0, np.nansum(stack, axis=0) / np.maximum(done, 1),
                                np.nan)
                ours = p == "lookahead"  # the default planner stands out in black
                ax.plot(mean, shares * 100, label=p, lw=2.5 if ours else 1.2,
                        color="black" if ours else colours.get(p))
        ax.set_title(_scene_label(s))
        ax.set_xlabel("path length (m)")
        ax.set_ylabel("targets found (%)")
        ax.grid(alpha=0.3)
    axes.flat[len(plan.scenes) - 1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scale_figure(runs: Sequence[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted((r["metrics"] for r in runs if r["case"]["table"] == "scale"),
                  key=lambda m: len(m["vehicles"]))
    if not rows:
        return
    n = [len(m["vehicles"]) for m in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(n, [max(v["path_length_m"] for v in m["vehicles"]) for m in rows], "o-",
            color="tab:blue", label="max path length")
    ax.set_xlabel("UAVs")
    ax.set_ylabel("max path length (m)", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(n, [(m["planner_step_ms"] or {}).get("p50", 0) for m in rows], "s--",
             color="tab:orange", label="planner step p50")
    ax2.set_ylabel("planner step p50 (ms)", color="tab:orange")
    ax2.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
