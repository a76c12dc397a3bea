"""``report.md`` and the figures of one case study: the paper's numbers beside ours, and the
paper's claim checked with confidence intervals.

What is case-specific (the paper's concept counts, points, figure and table, the map picture,
whether the 3-D concept figures are drawn) comes from the case's record
(:func:`fconcepts.cases.get` of ``result.config.case``); a case without paper numbers or a
picture gets "not reported" columns and no map figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fconcepts import cases
from fconcepts.io import atomic_write_text
from fconcepts.metrics import episode_window, paired_difference, threshold_table, window_mean


def _fmt_ep(e: int) -> str:
    return str(int(e)) if e else "never"


def case_options(cfg) -> dict:
    """The world options of a protocol, as the case's ``build`` (and ``draw``) takes them."""
    return cases.get(cfg.case).build_kwargs(cfg.options)


def _concepts_table(result) -> list[str]:
    h = result.source.hierarchy
    paper = cases.get(result.config.case).paper_concepts
    missing = "not reported" if paper is None else "-"
    paper = paper or ()
    lines = ["| level | eps | concepts (ours) | concepts (paper) |", "|---|---|---|---|"]
    for i, level in enumerate(h.levels):
        p = paper[i] if i < len(paper) else missing
        lines.append(f"| {i + 1} | {level.eps:g} | {len(level.concepts)} | {p} |")
    for i in range(len(h.levels), len(paper)):
        lines.append(f"| {i + 1} | - | (not built) | {paper[i]} |")
    return lines


def _threshold_lines(tab, conditions) -> list[str]:
    head = "| level | reward | " + " | ".join(f"{c}: episodes [95% CI]" for c in conditions)
    lines = [head + " |", "|---" * (2 + len(conditions)) + "|"]
    for i, lev in enumerate(tab.levels):
        cells = [f"{_fmt_ep(tab.episodes[c][i])} [{_fmt_ep(tab.low[c][i])}, "
                 f"{_fmt_ep(tab.high[c][i])}]" for c in conditions]
        lines.append(f"| {int(lev * 100)} % | {tab.targets[i]:.2f} | " + " | ".join(cells) + " |")
    return lines


def _verdict_thresholds(tab, a: str, b: str) -> tuple[list[str], int, int]:
    """Per level: lower, higher or not distinguishable (bootstrap intervals overlap)."""
    out, lower, higher = [], 0, 0
    never = 10**9

    def ep(arr, c, i):
        return arr[c][i] if arr[c][i] else never

    for i, lev in enumerate(tab.levels):
        if ep(tab.high, a, i) < ep(tab.low, b, i):
            verdict, lower = "lower", lower + 1
        elif ep(tab.high, b, i) < ep(tab.low, a, i):
            verdict, higher = "higher", higher + 1
        else:
            verdict = "not distinguishable (intervals overlap)"
        out.append(f"{int(lev * 100)} %: {verdict}")
    return out, lower, higher


def claim_section(result, tab) -> list[str]:
    """The paper's claim, checked: early reward up, episodes to each threshold down."""
    d = result.data
    if "hierarchy" not in d or "none" not in d:
        return ["(the claim needs both conditions `none` and `hierarchy`)"]
    a, b = d["hierarchy"]["returns"], d["none"]["returns"]
    first, last = (episode_window(a.shape[1], w) for w in ("jumpstart", "asymptote"))
    early = paired_difference(window_mean(a, "jumpstart"), window_mean(b, "jumpstart"))
    late = paired_difference(window_mean(a, "asymptote"), window_mean(b, "asymptote"))
    per_level, lower, higher = _verdict_thresholds(tab, "hierarchy", "none")
    raises = early.low > 0
    lines = [
        f"- Mean return over episodes 1-{first.stop}: with transfer "
        f"{early.mean_a:.2f}, without {early.mean_b:.2f}; paired difference "
        f"{early.diff:+.2f} [95% CI {early.low:+.2f}, {early.high:+.2f}], paired t-test "
        f"p = {early.p_value:.3g} ({early.n} paired runs).",
        f"- Mean return over the last {last.stop - last.start} episodes: with transfer "
        f"{late.mean_a:.2f}, without {late.mean_b:.2f}; difference {late.diff:+.2f} "
        f"[{late.low:+.2f}, {late.high:+.2f}], p = {late.p_value:.3g}.",
        "- Episodes to reach each level, transfer against none: " + "; ".join(per_level) + ".",
        "",
        "**Verdict.** "
        + ("Transfer raises the mean reward in the early episodes"
           if raises else "Transfer does *not* raise the mean reward in the early episodes "
                          "significantly" if early.high >= 0 else
           "Transfer *lowers* the mean reward in the early episodes")
        + f"; it lowers the episodes needed at {lower} of {len(tab.levels)} levels"
        + (f" and raises them at {higher}" if higher else "") + ".",
    ]
    return lines


def _softmax(v: np.ndarray, tau: float) -> np.ndarray:
    e = np.exp((v - v.max()) / tau)
    return e / e.sum()


def why_section(result, world) -> list[str]:
    """What the hierarchy advises, measured: advice quality against chance, and how flat the
    advised softmax is. The true optimum is used for measurement only."""
    from fconcepts.perception import decision_states

    if "hierarchy" not in result.data:
        return []
    cfg, h = result.config, result.source.hierarchy
    top = h.top_concept()
    av = np.asarray(top.action_values, dtype=float)
    tau0, tau_end = float(cfg.learner.temperature(0)), float(cfg.learner.tau_min)
    p0 = np.round(_softmax(av, tau0), 3).tolist()
    p_end = np.round(_softmax(av, tau_end), 3).tolist()
    lines = [
        f"- The target starts with Q(s) = the top concept's action_values "
        f"{np.round(av, 3).tolist()} (unit length, SPEC 7 step 2). A softmax over them picks "
        f"actions with probabilities {p0} at the first episode's temperature {tau0:.2f}, "
        f"{p_end} at tau = {tau_end:g}.",
        f"- A fresh state's functional point has u = U0 / L = {cfg.learner.U0:g} on every "
        f"untried action, so eq. 15 divides every centre gap by about {cfg.learner.U0 + 1:g}: "
        "the lookup barely depends on the state, and fresh states are advised alike.",
    ]
    d = result.data["hierarchy"]
    advised = int(d["advised"].sum())
    if result.optimal is not None and advised:
        quality = d["advised_optimal"].sum() / advised
        chance = float(result.optimal[decision_states(world)].mean())
        lines.append(
            f"- Advice quality: {quality:.3f} of the {advised} advised steps had an optimal "
            f"advised best action (value iteration on the world, for measurement only); an "
            f"action drawn uniformly is optimal with probability {chance:.3f} in the average "
            "decision state.")
    lines.append(f"- The hierarchy chose {d['advised'].sum(axis=1).mean():.0f} steps per run "
                 f"on average ({d['advised'][:, 0].mean():.0f} in the first episode, "
                 f"{d['advised'][:, :10].sum(axis=1).mean():.0f} in the first 10).")
    return lines


def write_report(result, world, perceptions, figures: bool = True) -> Path:
    """Write ``report.md`` (and the figures) into the case's folder."""
    cfg, src, folder = result.config, result.source, result.folder
    conditions = list(result.data)
    curves = {c: result.data[c]["returns"] for c in conditions}
    # the levels are fractions of none's curve: without none they are not measured
    tab = threshold_table(curves, baseline="none", n_boot=500, seed=cfg.seed) \
        if "none" in curves else None
    if figures:
        from fconcepts.figures import make_figures
    figs = make_figures(result, world, perceptions) if figures else []
    case = cases.get(cfg.case)
    paper_points = case.paper_points
    table = f" ({case.paper_table})" if case.paper_table else ""
    lines = [
        f"# {case.name}: reproduction of Mousavi et al. (2015)", "",
        f"{cfg.runs} runs x {cfg.episodes} episodes per condition ({', '.join(conditions)}), "
        f"{cfg.seeds_line()}; wall time {result.seconds:.1f} s. Parameters: `config.json`.",
        "",
        "## Source agent", "",
        f"- Learned {cfg.source_episodes} episodes ({src.n_cut} cut at "
        f"{cfg.learner.max_steps} steps).",
        f"- Greedy policy: success rate {src.greedy.success_rate:.3f}, mean return "
        f"{src.greedy.mean_return:.2f}, mean length {src.greedy.mean_length:.1f} over "
        f"{src.greedy.episodes} episodes; the optimal policy (value iteration): success "
        f"{src.optimal.success_rate:.3f}, mean return {src.optimal.mean_return:.2f}.",
        f"- Functional points: {src.n_points} ({src.n_dropped} states left out: unvisited or "
        f"L = 0); the paper: {paper_points if paper_points else 'not reported'}.",
        "",
        "## Concepts per level", "", *_concepts_table(result), "",
        f"## Episodes to reach x % of max reward{table}", "",
        "Levels are `R0 + x (Rmax - R0)` of the no-transfer run-mean curve (SPEC 8); the "
        "interval is the 95 % percentile interval of the same figure over 500 bootstrap "
        "resamples of the runs. "
        + ("The paper's numbers for this table did not survive in our copy of the paper, so "
           "they cannot be set beside ours." if table else
           "The paper has no such table for this case."), "",
        *(_threshold_lines(tab, conditions) if tab is not None else
          ["(not measured: the levels are fractions of the curve of `none`, which did not "
           "run)"]), "",
        "## The paper's claim, checked", "", *claim_section(result, tab), "",
        "## Why: what the hierarchy advises", "", *why_section(result, world), "",
        "## Other measures", "",
    ]
    for c in conditions:
        d = result.data[c]
        lines.append(f"- `{c}`: mean episode length {d['lengths'].mean():.1f}, "
                     f"{int(d['cut'].sum())} episodes cut, mean advised steps per episode "
                     f"{d['advised'].mean():.2f} (first episode {d['advised'][:, 0].mean():.1f}).")
    if figs:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figs]
    path = folder / "report.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path

