"""The paper's claims against the run: (claim, paper, workbench, verdict, reason) rows.

A verdict is read off the records, never recomputed: "holds", "differs", "not checkable"
or "n/a". The tolerances below are what a claim of the paper is held to.
"""

from ocp.settings import DEFAULTS

from ..results import fmt_to_accuracy, fmt_value

__all__ = ["claims_table", "agrees_with_printed", "limit_verdict", "THEOREM_RELATIVE_GAP", "ERROR_DECAY"]

#: Theorems 1 and 3 hold when the simulated limit is within this of the predicted one.
THEOREM_RELATIVE_GAP = DEFAULTS.theorem_relative_gap
#: Theorem 2 holds when the estimation errors fall below this fraction of their start.
ERROR_DECAY = DEFAULTS.error_decay

def agrees_with_printed(value, printed):
    """True when ``value`` rounds to ``printed`` at the digits the paper printed it with."""
    text = repr(float(printed))
    decimals = len(text.split(".")[1]) if "." in text and "e" not in text else 0
    return bool(abs(value - printed) <= 0.5 * 10.0 ** (-decimals) * (1 + 1e-12))


def limit_verdict(gap, accuracy):
    """A theorem's limit against its simulation: "holds" within THEOREM_RELATIVE_GAP;
    "not checkable" where the gap is above it but within ``accuracy``, what double precision
    can tell apart there (the prediction's rounding, eps times its condition, or the
    spread of the two simulations); else "differs"."""
    if gap is not None and gap < THEOREM_RELATIVE_GAP:
        return "holds"
    if gap is not None and accuracy is not None and gap <= accuracy:
        return "not checkable"
    return "differs"


def _verdict(ok):
    return "holds" if ok else "differs"


def _paper_rows(run, ref):
    """Rows for the values the scenario's [reference] table says the paper prints."""
    rows = []
    c = run.core.centralized
    ob = run.observer
    l2 = run.core.graph.lambda2_leader_graph
    if ref.lambda2 is not None:
        rows.append(("Section 5: lambda_2(L_1)", fmt_value(ref.lambda2), f"{l2:.6f}",
                     _verdict(agrees_with_printed(l2, ref.lambda2)), ""))
    if ref.chi is not None and ob is not None and ob.observer.status == "ok":
        o = ob.observer
        bound = o.chi_paper_bound
        rows.append((f"Section 5: chi = {fmt_value(ref.chi)} following (16)", fmt_value(ref.chi),
                     f"(16) = {fmt_value(bound)}; exact threshold {fmt_value(o.exact_threshold)}",
                     _verdict(bound is not None and agrees_with_printed(bound, ref.chi)),
                     "see docs/reproduction.md"))
    if ref.p_centralized is not None and c.status == "ok":
        rows.append((f"Section 5: centralized limit ~ {fmt_value(ref.p_centralized)}",
                     fmt_value(ref.p_centralized), f"{c.p_predicted:.6g}",
                     _verdict(agrees_with_printed(abs(c.p_predicted), ref.p_centralized)),
                     "computed from the printed x(0), z(0), a = 4, unit control weight"))
    if ref.p_distributed is not None and ob is not None and ob.distributed.status == "ok":
        d = ob.distributed
        lo, hi = d.p_range_over_observer_box
        rows.append((f"Section 5: distributed limit ~ {fmt_value(ref.p_distributed)}",
                     fmt_value(ref.p_distributed), f"{d.p_simulated:.6g} "
                     f"(seeded xhat0); range over the box [{lo:.4g}, {hi:.4g}]",
                     "not checkable", "observer initial states not given in the paper"))
    return rows


def claims_table(sc, run):
    """(claim, paper, workbench, verdict, reason) rows."""
    rows = []
    a = run.core.assumptions
    rows.append(("Lemma 1: SP(alpha) = S(alpha) (ker Q = span alpha)", "holds if G connected",
                 fmt_value(a["connected"]["holds"]), "holds" if a["connected"]["holds"] else "n/a",
                 a["connected"]["detail"]))
    c = run.core.centralized
    if c.status == "ok":
        rows.append(("Lemma 3: one zero eigenvalue, rest stable", "yes",
                     f"{c.n_nonnegative_eigenvalues} eigenvalue(s) with Re >= 0; zero eigenvalue "
                     f"relative to norm {c.zero_eigenvalue_relative:.1e}",
                     "holds" if c.n_nonnegative_eigenvalues == 1 else "differs", ""))
        rel = abs(c.p_simulated - c.p_predicted) / abs(c.p_predicted) if c.p_predicted else None
        several = c.zero_modes is not None and c.zero_modes > 1
        # two simulations that differ by more than the gap cannot confirm it
        spread = (c.cross_check or {}).get("p_relative_difference")
        rows.append(("Theorem 1: x_inf = (psi_hat' xbar0) x*", "yes",
                     f"predicted {c.p_predicted:.10g}, simulated "
                     f"{fmt_to_accuracy(c.p_simulated, spread)}",
                     "differs" if several else limit_verdict(rel, spread),
                     (f"{c.zero_modes} zero modes: the limit is {fmt_value(c.limit_pattern_residual, '.1e')} "
                      "away from the pattern ray" if several else f"relative gap {fmt_value(rel, '.1e')}"
                      + (f", the two simulations differ by {spread:.1e}" if spread is not None
                         and rel is not None and rel >= THEOREM_RELATIVE_GAP else ""))))
    else:
        rows.append(("Lemma 3 / Theorem 1", "yes", "n/a", "not checkable", c.reason or ""))
    d = run.observer.distributed if run.observer is not None else None
    if d is not None and d.status == "ok":
        rows.append(("Theorem 2: estimation errors -> 0", "yes",
                     f"final/initial {d.estimation_error_final:.1e}",
                     "holds" if d.estimation_error_final < ERROR_DECAY else "differs", ""))
        acc = d.prediction_relative_accuracy
        rows.append(("Theorem 3: distributed limit", "yes",
                     f"predicted {fmt_to_accuracy(d.p_predicted, acc)}, simulated "
                     f"{fmt_to_accuracy(d.p_simulated, acc)}",
                     limit_verdict(d.relative_gap, acc),
                     f"relative gap {d.relative_gap:.1e}, cond(W) {d.condition_W:.1e}"
                     + (f", the prediction's rounding {acc:.1e}" if acc is not None
                        and acc >= THEOREM_RELATIVE_GAP else "")))
    elif d is not None:
        rows.append(("Theorems 2-3", "yes", "n/a", "not checkable", d.reason or ""))
    return rows + _paper_rows(run, sc.reference)

