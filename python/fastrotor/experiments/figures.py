"""The experiments' figures (matplotlib, from the ``paper`` extra; drawn with the Agg backend,
no display needed). Each function draws from results already computed and returns the file
names it wrote."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..control import ClosedLoopResult
from ..metrics import BLOCKS
from ..simulator import SCHEMES
from . import require
from .closed_loop import FIG3_COMPENSATIONS, ControlRuns, Fig3Rows
from .labels import BLOCK_LABELS, MODEL_LABELS, PLANT_LABELS
from .scenario import CONTROL_SCENARIO, dt_key


def _pyplot() -> Any:
    matplotlib = require("matplotlib", "the figures")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def open_loop_figures(
    out: Path, results: dict[str, Any], trajectories: dict[str, dict[str, np.ndarray]], dt: float
) -> list[str]:
    """Fig. 1 (3D trajectory and attitude), the step study and the error over time at step ``dt``."""
    plt = _pyplot()

    names = []
    traj = trajectories[dt_key(dt)]
    t = np.arange(traj["ne"].shape[0]) * dt

    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for m, style in (("ne", "-"), ("el", "--"), ("rel", ":")):
        q = traj[m]
        ax.plot(q[:, 0], q[:, 1], q[:, 2], style, label=MODEL_LABELS[m])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("3D trajectory (paper scenario)")
    ax.legend()
    ax2 = fig.add_subplot(1, 2, 2)
    for i, lab in enumerate(("eta1 (roll) ", "eta2 (pitch)", "eta3 (yaw)")):
        ax2.plot(t, traj["ne"][:, 3 + i], label=f"{lab} N-E")
        ax2.plot(t, traj["el"][:, 3 + i], "--", label=f"{lab} E-L")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("Euler angles [rad]")
    ax2.set_title(f"Attitude, {dt * 1e3:g} ms, r-E-L overlaps N-E")
    ax2.legend(fontsize=7)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig1_trajectory_attitude.png", dpi=110)
    plt.close(fig)
    names.append("fig1_trajectory_attitude.png")

    ss = results.get("step_study")
    if ss:
        fig, axes = plt.subplots(2, 2, figsize=(11, 8))
        dts = np.array(ss["dts"])
        for ax, blk in zip(axes.ravel(), BLOCKS):
            for scheme in SCHEMES:
                rel = [ss["rmse"][scheme][dt_key(d)]["rel"][blk] for d in dts]
                el = [ss["rmse"][scheme][dt_key(d)]["el"][blk] for d in dts]
                (line,) = ax.loglog(dts * 1e3, rel, "o-", label=f"r-E-L {scheme}")
                ax.loglog(dts * 1e3, el, "x--", color=line.get_color(), alpha=0.6, label=f"E-L {scheme}")
            ax.set_xlabel("step [ms]")
            ax.set_ylabel(BLOCK_LABELS[blk])
            ax.set_title(f"{blk}: error against N-E")
            ax.grid(True, which="both", alpha=0.3)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
        fig.suptitle("Step-size study: r-E-L (solid) falls at each scheme's order, E-L (dashed) is flat")
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        fig.savefig(out / "error_vs_step.png", dpi=110)
        plt.close(fig)
        names.append("error_vs_step.png")

    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    for ax, (blk, sl) in zip(axes.ravel(), BLOCKS.items()):
        for m in ("el", "rel"):
            err = np.linalg.norm(traj[m][:, sl] - traj["ne"][:, sl], axis=1)
            ax.semilogy(t[1:], err[1:], label=f"{MODEL_LABELS[m]} - N-E")
        unit = BLOCK_LABELS[blk].split("[")[1].rstrip("]")
        ax.set_ylabel(f"|error| {blk} [{unit}]")
        ax.set_title(f"{blk}, {dt * 1e3:g} ms")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "error_over_time.png", dpi=110)
    plt.close(fig)
    names.append("error_over_time.png")
    return names


def fig3(fig3_rows: Fig3Rows, kind: str, plant: str, info: dict[str, Any], path: Path) -> None:
    """The paper's Fig. 3 layout: columns E-L and r-E-L, rows the three Ki levels; ``kind``
    ``"attitude"`` or ``"position"`` error; ``info`` is ``results["control"]["fig3"]``."""
    plt = _pyplot()
    rows, scales = fig3_rows.rows, fig3_rows.scales

    fig, axes = plt.subplots(3, 2, figsize=(10, 8.5), sharex=True, squeeze=False)
    labels = {"attitude": [r"$e_{\phi}$", r"$e_{\theta}$", r"$e_{\psi}$"], "position": [r"$e_x$", r"$e_y$", r"$e_z$"]}[
        kind
    ]
    letters = "abcdef"
    for i, (row, s) in enumerate(zip(rows, scales)):
        for j, comp in enumerate(FIG3_COMPENSATIONS):
            ax = axes[i][j]
            r = row[comp]
            err = r.attitude_error if kind == "attitude" else r.position_error
            assert r.t is not None and err is not None
            for k in range(3):
                ax.plot(r.t, err[:, k], lw=0.9, label=labels[k])
            verdict = "stable" if r.stable else f"unstable: {r.status.replace('_', ' ')} at {r.violation_time:.2f} s"
            name = "E-L" if comp == "el" else "r-E-L"
            ki = info["plants"][plant]["ki_roll_pitch"][i]
            ax.set_title(f"({letters[2 * i + j]}) {name}, Ki x{s:.3g} ({ki:.4g} 1/s^3): {verdict}", fontsize=8.5)
            ax.grid(alpha=0.3)
            ax.set_ylabel("attitude error [rad]" if kind == "attitude" else "position error [m]")
            if kind == "attitude":
                lim = 0.6
                ax.set_ylim(-lim, lim)
            if i == 2:
                ax.set_xlabel("time [s]")
        axes[i][0].legend(loc="upper right", fontsize=8)
    plant_name = PLANT_LABELS[plant]
    sc, mg = info["scenario"], info["plants"][plant]["margins_ki"]
    fig.suptitle(
        f"Fig. 3 on the {plant_name}: closed-loop {kind} error, E-L (left) / r-E-L (right) compensation\n"
        f"helix demanding tilt {sc['tilt']:g} rad (rate {sc['rate']:.3g} rad/s, yaw {sc['yaw']}), where the models "
        f"differ; Ki margins there: E-L {mg['el']:.4g}, r-E-L {mg['rel']:.4g}\n"
        "rows: Ki levels placed as the paper's 8e3 / 15.5e3 / 16e3: both stable, between the margins, above both; "
        + info.get("actuator", ""),
        fontsize=9.5,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def tracking_3d(runs: dict[str, dict[str, ClosedLoopResult]], path: Path) -> None:
    """Top: the 3D paths with the reference; bottom: the position error norm over time (the
    paths overlap at the scale of the helix)."""
    plt = _pyplot()

    plants = list(runs)
    styles = {"el": ("tab:red", "-"), "rel": ("tab:blue", ":"), "none": ("tab:green", "-.")}
    fig = plt.figure(figsize=(6.5 * len(plants), 9.5))
    grid = fig.add_gridspec(2, len(plants), height_ratios=[2.2, 1.0])
    for i, plant in enumerate(plants):
        ax = fig.add_subplot(grid[0, i], projection="3d")
        first = next(iter(runs[plant].values()))
        assert first.p_ref is not None
        ax.plot(*first.p_ref.T, "k--", lw=1.5, label="reference helix")
        for comp, r in runs[plant].items():
            assert r.q is not None
            c, ls = styles[comp]
            ax.plot(*r.q[:, 0:3].T, color=c, ls=ls, lw=1.2, label=f"{comp}: RMSE {r.position_rmse * 1e3:.3g} mm")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(PLANT_LABELS[plant], fontsize=10)
        ax.legend(fontsize=8, loc="upper left")
        ax2 = fig.add_subplot(grid[1, i])
        for comp, r in runs[plant].items():
            assert r.t is not None and r.position_error is not None
            c, ls = styles[comp]
            ax2.semilogy(r.t, np.linalg.norm(r.position_error, axis=1), color=c, ls=ls, lw=1.0, label=comp)
        ax2.axvline(CONTROL_SCENARIO["transient"], color="0.5", lw=0.8, ls="--")
        ax2.set_xlabel("time [s]")
        ax2.set_ylabel("|p_ref - p| [m]")
        ax2.grid(alpha=0.3, which="both")
        ax2.legend(fontsize=8)
    fig.suptitle(
        "Helix tracking at the nominal gains (RMSE over t >= 5 s, dashed line: end of the transient)", fontsize=11
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def actuator_words(ctl: dict[str, Any] | None) -> str:
    """The experiment's actuator in words, from ``results["control"]["scenario"]``."""
    motor = ((ctl or {}).get("scenario") or {}).get("motor")
    if not motor:
        return "ideal actuators (N-E: instant rotor speeds; MuJoCo: its rotor servo)"
    return f"first-order motors tau_m = {1e3 * motor['time_constant']:g} ms on both plants (Jr u_dot on N-E)"


def margin_vs_tilt(mvt: dict[str, dict[str, list[dict[str, Any]]]], path: Path, actuator: str = "") -> None:
    """The stability margin against the demanded tilt: a panel per plant (columns) and scaling
    (rows: all attitude gains, Ki alone), a line per compensation (solid: yaw held, dashed: yaw
    tangent); ``actuator`` (words) goes into the title."""
    plt = _pyplot()
    plants = [p for p in mvt if mvt[p]]
    fig, axes = plt.subplots(2, len(plants), figsize=(6.0 * len(plants), 8.0), squeeze=False, sharex=True)
    colors = {"el": "tab:red", "rel": "tab:blue", "none": "tab:green"}
    widths = {"el": 1.5, "rel": 3.0, "none": 1.2}  # r-E-L wide: where lines coincide it shows
    names = {"el": "E-L", "rel": "r-E-L", "none": "none"}
    for j, plant in enumerate(plants):
        for i, (key, what) in enumerate(
            (("margin", "all attitude gains (kp, ki, kd)"), ("margin_ki", "attitude Ki alone"))
        ):
            ax = axes[i][j]
            for comp, rows in mvt[plant].items():
                for yaw, ls, mk in (("held", "-", "o"), ("tangent", "--", "s")):
                    pts = [(r["tilt"], r[key]) for r in rows if r["yaw"] == yaw and np.isfinite(r[key])]
                    if pts:
                        # margin 0 (unstable at the nominal gains) drawn as an x at scale 0.8
                        x, y = zip(*pts)
                        yy = [v if v > 0 else 0.8 for v in y]
                        ax.semilogy(
                            x,
                            yy,
                            ls=ls,
                            lw=widths[comp],
                            marker=mk,
                            ms=4,
                            color=colors[comp],
                            label=f"{names[comp]}, yaw {yaw}",
                        )
                        zx = [a for a, v in zip(x, y) if v <= 0]
                        if zx:
                            ax.semilogy(zx, [0.8] * len(zx), ls="none", marker="x", ms=9, color=colors[comp])
            ax.set_title(f"{PLANT_LABELS[plant]}: margin of {what}", fontsize=10)
            ax.set_ylabel("largest stable scale")
            ax.grid(alpha=0.3, which="both")
            if i == 1:
                ax.set_xlabel("tilt demanded by the helix [rad]")
            ax.legend(fontsize=7.5)
    fig.suptitle(
        "Stability margin against the demanded attitude (helices of radius 2 m, rate sqrt(g tan(tilt) / R));\n"
        + (f"{actuator}; " if actuator else "")
        + "x at 0.8: unstable already at the nominal gains (margin 0)",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def control_figures(out: Path, runs: ControlRuns, results: dict[str, Any] | None = None) -> list[str]:
    """Every Fig. 3 (plant x attitude/position), the 3D tracking figure and (from
    ``results``, the ``"control"`` part) the margin-vs-tilt figure."""
    names = []
    if results and results.get("margin_vs_tilt"):
        margin_vs_tilt(results["margin_vs_tilt"], out / "margin_vs_tilt.png", actuator_words(results))
        names.append("margin_vs_tilt.png")
    for plant, rows in runs.fig3.items():
        for kind in ("attitude", "position"):
            name = f"fig3_{kind}_{plant}.png"
            assert results is not None
            fig3(rows, kind, plant, results["fig3"], out / name)
            names.append(name)
    if runs.tracking:
        tracking_3d(runs.tracking, out / "tracking_3d.png")
        names.append("tracking_3d.png")
    return names
