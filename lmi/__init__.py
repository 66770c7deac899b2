"""lmi: the coupling-gain condition of Section 4 posed as cvxpy LMIs (Clarabel)."""
