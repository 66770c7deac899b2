"""The figures of a run (matplotlib, PNG): each renders a record, nothing is recomputed."""

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["png_bytes", "run_axes", "trajectories", "graph_figure", "make_figures"]


def png_bytes(fig):
    """The figure as PNG bytes (the figure is closed). A figure made by :func:`run_axes` keeps
    its fixed margins; any other is cropped to its contents ("tight"), which costs a second
    layout pass."""
    buf = io.BytesIO()
    tight = None if getattr(fig, "_fixed_margins", False) else "tight"
    fig.savefig(buf, format="png", dpi=110, bbox_inches=tight)
    plt.close(fig)
    return buf.getvalue()


#: Margins of a run figure in inches (left, bottom, right, top): room for a tick label of
#: nine characters and an axis label on the left, the tick and axis labels below, the title
#: above.
RUN_MARGINS = (1.0, 0.6, 0.15, 0.35)


def run_axes(figsize, bottom=None):
    """A figure of one axes with :data:`RUN_MARGINS` (``bottom`` in inches overrides the lower
    margin, for rotated tick labels): saved as it is laid out, without the cropping pass.
    The tests draw every run figure and check that its contents stay inside it."""
    left, low, right, top = RUN_MARGINS
    low = low if bottom is None else bottom
    w, h = figsize
    fig, ax = plt.subplots(figsize=figsize)
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=low / h, top=1 - top / h)
    fig._fixed_margins = True
    return fig, ax


def trajectories(run):
    """The arrays the figures need, as the sections computed them (saved as trajectories.npz
    so that ``figures`` redraws without recomputing)."""
    out = {}
    traj = run.core.trajectory
    if traj is not None:
        out["central_t"], out["central_x"] = traj["t"], traj["x"]
    ob = run.observer
    if ob is not None and ob.run is not None and ob.distributed.status == "ok":
        out["dist_t"], out["dist_xbar"], out["dist_errors"] = ob.run.t, ob.run.xbar, ob.run.errors
        out["dist_chi"] = np.array(ob.run.chi)
    return out


def _trajectory_png(t, X, n, p, title):
    """Agent states against time with the predicted limits +-p dashed."""
    fig, ax = run_axes((6, 4))
    for k in range(n):
        ax.plot(t, X[:, k], lw=1, label=f"agent {k + 1}" if n <= 10 else
                ("agents 1..n" if k == 0 else None))
    ax.axhline(p, color="k", ls="--", lw=1, label="predicted limits +-p")
    ax.axhline(-p, color="k", ls="--", lw=1)
    ax.legend(fontsize=7, ncol=2, loc="best")
    ax.set_xlabel("time t (dimensionless, as in the paper)")
    ax.set_ylabel("agent state x_i(t) (state units)")
    ax.set_title(title)
    return png_bytes(fig)


def graph_figure(pr):
    """The graph with its leaders and the target pattern (a heat map for grids, paper Fig. 5)."""
    fig, ax = run_axes((5.5, 4))
    leaders = set(pr.leaders)
    if pr.graph.kind == "grid":
        rows_, cols_ = pr.graph.shape
        img = pr.alpha.reshape(cols_, rows_).T          # column-major numbering
        ax.imshow(img, cmap=matplotlib.colors.ListedColormap(["gold", "tab:blue"]), vmin=-1, vmax=1)
        for k in range(pr.n):
            r_, c_ = k % rows_, k // rows_
            ax.text(c_, r_, str(k + 1), ha="center", va="center", fontsize=9)
            if k in leaders:
                ax.add_patch(plt.Rectangle((c_ - 0.45, r_ - 0.45), 0.9, 0.9, fill=False,
                                           edgecolor="red", lw=2.5))
        ax.set_xticks(range(cols_), [str(k + 1) for k in range(cols_)])
        ax.set_yticks(range(rows_), [str(k + 1) for k in range(rows_)])
        ax.set_xlabel("grid column")
        ax.set_ylabel("grid row")
    else:
        pos = pr.graph.positions()
        for i, j in pr.graph.edges:
            ax.plot([pos[i][1], pos[j][1]], [-pos[i][0], -pos[j][0]], color="0.7", lw=1, zorder=1)
        for k in range(pr.n):
            ax.scatter(pos[k][1], -pos[k][0], s=500, c="tab:blue" if pr.alpha[k] > 0 else "gold",
                       edgecolors="red" if k in leaders else "k",
                       linewidths=3 if k in leaders else 1, zorder=2)
            ax.annotate(str(k + 1), (pos[k][1], -pos[k][0]), ha="center", va="center",
                        fontsize=9, zorder=3)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_aspect("equal")
    ax.set_title("target pattern: blue = +1, yellow = -1; red = leader")
    return [("graph_pattern.png", "The graph with its leaders (red frames or rings) and the target "
             "pattern alpha (paper Fig. 5).", png_bytes(fig))]


#: The figures each producer draws, for the names of those it cannot.
_CENTRALIZED = ("centralized.png", "pattern_reached.png")
_DISTRIBUTED = ("distributed.png", "estimation_errors.png")
_NO_TRAJECTORIES = ("trajectories.npz has no {} trajectory (a run written with --no-report "
                    "keeps none: run again without it)")


def _centralized_figures(pr, c, traj, skipped):
    """The centralized trajectories (paper Fig. 2) and the pattern reached against the target."""
    if c is None or getattr(c, "status", None) == "not_applicable":
        skipped.append((_CENTRALIZED, "the centralized loop is not applicable"))
        return []
    if "central_t" not in traj:
        skipped.append((_CENTRALIZED, _NO_TRAJECTORIES.format("centralized")))
        return []
    figs = []
    png = _trajectory_png(traj["central_t"], traj["central_x"], pr.n, c.p_predicted,
                          f"centralized loop; dashed: predicted limits +-{abs(c.p_predicted):.4g}")
    figs.append(("centralized.png", "Agent states under the centralized optimal control "
                 "(paper Fig. 2); they settle on +-p (Theorem 1), dashed.", png))
    fig, ax = run_axes((6, 3.5))
    k = np.arange(1, pr.n + 1)
    ax.bar(k - 0.2, traj["central_x"][-1, :pr.n], width=0.4, label="reached x(t_end)")
    ax.bar(k + 0.2, c.p_predicted * pr.alpha, width=0.4, label="target p * alpha")
    ax.set_xlabel("agent i")
    ax.set_ylabel("state")
    ax.legend(fontsize=8)
    ax.set_title("pattern reached vs target (centralized)")
    figs.append(("pattern_reached.png", "The state reached at the end of the centralized "
                 "simulation next to the target p * alpha: the bars pair up agent by agent.",
                 png_bytes(fig)))
    return figs


def _distributed_figures(pr, d, traj, skipped):
    """The distributed trajectories (paper Fig. 3) and the estimation errors (log)."""
    if d is None or d.status != "ok":
        skipped.append((_DISTRIBUTED, "results.json has no distributed loop (the observer "
                        "section was not run, or its loop is not applicable)"))
        return []
    if "dist_t" not in traj:
        skipped.append((_DISTRIBUTED, _NO_TRAJECTORIES.format("distributed")))
        return []
    figs = []
    png = _trajectory_png(traj["dist_t"], traj["dist_xbar"], pr.n, d.p_predicted,
                          f"distributed loop, chi = {float(traj['dist_chi']):.4g}; "
                          "dashed: Theorem 3 limits")
    figs.append(("distributed.png", "Agent states under the distributed control (paper Fig. 3); "
                 "dashed lines are Theorem 3's predicted limits +-p.", png))
    fig, ax = run_axes((6, 4))
    E = np.maximum(traj["dist_errors"], 1e-300)
    for j in range(pr.m):
        ax.semilogy(traj["dist_t"], E[:, j], lw=1, label=f"leader {pr.leaders[j] + 1}")
    ax.set_xlabel("time t (dimensionless, as in the paper)")
    ax.set_ylabel("estimation error |e_j(t)|")
    ax.set_ylim(max(E.min(), 1e-20), E.max() * 10)
    if pr.m <= 10:
        ax.legend(fontsize=7)
    ax.set_title("observer estimation errors (log scale)")
    figs.append(("estimation_errors.png", "Estimation errors of each leader's observer; they "
                 "decay exponentially (Theorem 2).", png_bytes(fig)))
    return figs


def _horizon_figures(opt, skipped):
    """J_inf - J_T against the horizon, with the predicted rate."""
    figs = []
    if opt is None or not opt.riccati_ode:
        skipped.append((("horizon_gap.png",), "results.json has no Riccati-ODE costs (the "
                        "finite-horizon section was not run, or not applicable)"))
    else:
        Ts = np.array([o["Tf"] for o in opt.riccati_ode])
        gaps = np.array([opt.cost_infinite - o["cost"] for o in opt.riccati_ode])
        fig, ax = run_axes((6, 4))
        ok = gaps > 0
        ax.semilogy(Ts[ok], gaps[ok], "o-", label="J_inf - J_T (Riccati ODE)")
        if opt.decay_rate_predicted and ok.any():
            i0 = np.flatnonzero(ok)[0]
            ax.semilogy(Ts, gaps[i0] * np.exp(-opt.decay_rate_predicted * (Ts - Ts[i0])), "--",
                        label=f"predicted rate 2 sigma = {opt.decay_rate_predicted:.3g}")
        ax.set_xlabel("horizon T_f (time units)")
        ax.set_ylabel("J_inf - J_T")
        ax.legend()
        ax.set_title("finite-horizon optimum approaching J_inf")
        figs.append(("horizon_gap.png", "J_inf - J_T against the horizon on a log axis, with the "
                     "rate predicted from the slowest closed-loop eigenvalue.", png_bytes(fig)))
    return figs


def _ladder_figures(ch, skipped):
    """The chi ladder's effective gains on a log axis, coloured by certificate."""
    figs = []
    if ch is None or not ch.computed:
        skipped.append((("chi_ladder.png",), "results.json has no chi ladder (the chi section "
                        "was not run, or not applicable)"))
    else:
        rungs = [r for r in ch.rungs if r.chi]
        keys = [r.key for r in rungs]
        fig, ax = run_axes((7, 4), bottom=1.2)
        vals = [r.effective_gain or np.nan for r in rungs]
        colors = ["tab:green" if r.certified else ("tab:gray" if r.certified is None
                  else "tab:red") for r in rungs]
        ax.bar(range(len(keys)), vals, color=colors)
        ax.set_yscale("log")
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels(keys, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("effective gain chi * lambda_max(T^-1)")
        ax.set_title("chi ladder (green certified, gray closed form, red uncertified)")
        figs.append(("chi_ladder.png", "The chi ladder on a log axis, from the paper's bound (16) "
                     "down to the exact stability threshold.", png_bytes(fig)))
    return figs


def make_figures(sc, run, traj, skipped=None):
    """Returns a list of (filename, caption, png bytes), from a run and its trajectories;
    ``skipped``, a list where given, receives (filenames, why) of each figure not drawn."""
    skipped = [] if skipped is None else skipped
    pr = sc.problem
    d = run.observer.distributed if run.observer is not None else None
    opt = run.finite_horizon.optimality if run.finite_horizon is not None else None
    return (graph_figure(pr) + _centralized_figures(pr, run.core.centralized, traj, skipped)
            + _distributed_figures(pr, d, traj, skipped) + _horizon_figures(opt, skipped)
            + _ladder_figures(run.chi, skipped))

