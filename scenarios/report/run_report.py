"""The run report: report.md, report.html and the comparison text of ``patternbench compare``.

Everything here renders a :class:`~scenarios.records.RunResult`; nothing is recomputed or
re-simulated. The tables carry the values of results.json verbatim (formatted), so a reader
can cross-check.
"""

import html

from ..results import fmt_value
from .claims import claims_table
from .page import Note, figure_html, html_page, table_html

__all__ = ["format_comparison", "render_markdown", "render_html"]

def format_comparison(fh):
    """The analytic-vs-numerical table as text (``patternbench compare``)."""
    opt = fh.optimality
    if opt.status in ("not_applicable", "refused"):
        return f"comparison {opt.status.replace('_', ' ')}: {opt.reason}"
    L = [f"J_inf = 1/2 xbar0' P- xbar0 = {opt.cost_infinite:.12g}",
         f"{'T_f':>6s} {'method':>26s} {'K':>6s} {'solver':>7s} {'cost':>18s} {'Riccati ODE J_T':>18s} "
         f"{'rel. gap':>9s} {'s':>7s}  status"]
    for r in fh.rows:
        cost = "n/a" if r.cost is None else f"{r.cost:.12g}"
        gap = "n/a" if r.relative_gap is None else f"{r.relative_gap:.2e}"
        L.append(f"{r.Tf:6g} {r.method:>26s} {r.intervals:6d} {r.solver:>7s} {cost:>18s} "
                 f"{r.riccati_ode_cost:18.12g} {gap:>9s} {r.seconds:7.3f}  {r.status}")
    L.append(f"J_T increasing: {opt.J_T_increasing}; below J_inf: {opt.J_T_below_J_inf}; "
             f"decay rate of J_inf - J_T observed {opt.decay_rate_observed} between the last two "
             f"horizons, {(opt.decay_rate_asymptotic or {}).get('rate')} asymptotically, vs "
             f"predicted {opt.decay_rate_predicted}")
    L.append(f"shooting optima not below J_T: {opt.shooting_not_below_J_T}")
    for o in opt.riccati_ode or []:
        if "closed_form" in o:
            L.append(f"  J_T at T_f = {o['Tf']:g}: {o['method']} trusted; closed form "
                     f"{o['closed_form']:.12g}, Hamiltonian steps {fmt_value(o['hamiltonian'], '.12g')} "
                     f"({o['hamiltonian_steps']} steps), spread {fmt_value(o['relative_spread'], '.1e')}"
                     + (f" [{o['note']}]" if o.get("note") else ""))
    return "\n".join(L)


def _md_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    # a pipe inside a cell is escaped the GFM way, so that "||T||" stays as written
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _optimality_rows(opt):
    return [
        ("J_inf = 1/2 xbar0' P- xbar0", fmt_value(opt.cost_infinite, ".12g")),
        ("cost of the feedback, simulated over [0, inf)", fmt_value(opt.feedback_cost_simulated, ".12g")),
        ("|J_inf - J_T| / J_inf at the largest T_f", fmt_value(opt.max_gap_largest_Tf, ".2e")),
        ("J_T increasing in T_f / below J_inf", f"{fmt_value(opt.J_T_increasing)} / "
                                                  f"{fmt_value(opt.J_T_below_J_inf)}"),
        ("decay rate of J_inf - J_T: last two T_f / asymptotic (Riccati ODE) / predicted 2 sigma",
         f"{fmt_value(opt.decay_rate_observed, '.4g')} / "
         f"{fmt_value((opt.decay_rate_asymptotic or {}).get('rate'), '.4g')} / "
         f"{fmt_value(opt.decay_rate_predicted, '.4g')}"),
        ("shooting optima not below J_T (beyond the references' spread)",
         fmt_value(opt.shooting_not_below_J_T))]


def _tables(sc, run):
    a = run.core.assumptions
    out = [("Assumptions", ("assumption", "holds", "detail"),
            [(k, fmt_value(v["holds"]), v["detail"]) for k, v in a.items()]),
           ("Claims of the paper", ("claim", "paper", "workbench", "verdict", "reason"),
            claims_table(sc, run))]
    fh = run.finite_horizon
    if fh is not None and fh.rows:
        opt = fh.optimality
        out.append(("Infinite horizon", ("quantity", "value"), _optimality_rows(opt)))
        if opt.riccati_ode and "closed_form" in opt.riccati_ode[0]:
            out.append(("Riccati ODE references", ("T_f", "trusted", "closed form", "Hamiltonian steps",
                                                   "steps", "relative spread"),
                        [(o["Tf"], o["method"], fmt_value(o["closed_form"], ".12g"),
                          fmt_value(o["hamiltonian"], ".12g"), o["hamiltonian_steps"],
                          fmt_value(o["relative_spread"], ".1e")) for o in opt.riccati_ode]))
        out.append(("Analytic vs numerical optima", ("T_f", "method", "intervals", "solver", "status",
                                                     "cost", "Riccati ODE J_T", "rel. gap", "seconds"),
                    [(r.Tf, r.method, r.intervals, r.solver, r.status, fmt_value(r.cost, ".10g"),
                      fmt_value(r.riccati_ode_cost, ".10g"), fmt_value(r.relative_gap, ".2e"),
                      fmt_value(r.seconds, ".3g")) for r in fh.rows]))
    ch = run.chi
    if ch is not None and ch.computed:
        out.append(("chi ladder", ("rung", "chi", "effective gain", "certified", "ratio to threshold",
                                   "seconds", "note"),
                    [(r.key, fmt_value(r.chi), fmt_value(r.effective_gain, ".4g"),
                      "closed form" if r.certified is None else fmt_value(r.certified),
                      fmt_value(r.ratio_to_exact_threshold, ".4g"), fmt_value(r.seconds, ".3g"),
                      Note(r.reason)) for r in ch.rungs]))
    if run.seconds:
        out.append(("Seconds by section", ("section", "seconds"),
                    [(k, fmt_value(v, ".3g")) for k, v in run.seconds.items()]))
    return out


def render_markdown(sc, run, figs):
    L = [f"# patternbench report: {sc.name}", "", sc.description, ""]
    for title, header, rows in _tables(sc, run):
        L += [f"## {title}", "", _md_table(header, rows), ""]
        # the notes shortened in the table, in full below it
        full = [(r[0], c.text) for r in rows for c in r if isinstance(c, Note)
                and c.short != c.text]
        if full:
            L += [f"- **{k}**: {text}" for k, text in full] + [""]
    L.append("## Figures")
    for name, cap, _ in figs:
        L += ["", f"![{cap}]({name})", "", f"*{cap}*"]
    return "\n".join(L) + "\n"



def render_html(sc, run, figs):
    """report.html: the tables and the figures (inlined) on one page."""
    esc = html.escape
    parts = [f"<h1>patternbench report: {esc(sc.name)}</h1><p>{esc(sc.description)}</p>"]
    for title, header, rows in _tables(sc, run):
        parts.append(f"<h2>{esc(title)}</h2>" + table_html(header, rows))
    parts.append("<h2>Figures</h2>")
    parts += [figure_html(png, cap, alt=name) for name, cap, png in figs]
    return html_page(f"patternbench {sc.name}", parts)
