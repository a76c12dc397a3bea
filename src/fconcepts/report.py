"""``report.md`` of one case study (its figures: :mod:`fconcepts.figures`): the paper's numbers
beside ours, flagged where our world differs from the paper's, and the paper's claim checked
with paired intervals (:mod:`fconcepts.transfer_metrics`).

What is case-specific (the paper's concept counts, points, figure and table, the map picture,
whether the concept figures are drawn) comes from the case's record
(:func:`fconcepts.cases.get` of ``result.config.case``); a case without paper numbers or a
picture gets "not reported" columns and no map figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fconcepts import cases
from fconcepts import statistics as st
from fconcepts.io import atomic_write_text
from fconcepts.metrics import PAPER_LEVELS, SMOOTHING, episode_window, level_name


def _fmt_ep(e: float) -> str:
    return "not reached" if np.isinf(e) else "undefined" if np.isnan(e) else str(int(e))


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
    return lines + world_differs(result)


def world_differs(result) -> list[str]:
    """A flag under every table set beside the paper's when our world is not the paper's
    (its number of functional points differs by more than a tenth)."""
    paper = cases.get(result.config.case).paper_points
    ours = result.source.n_points
    if not paper or abs(ours - paper) <= 0.1 * paper:
        return []
    return ["", f"**Our world differs from the paper's**: the paper reports {paper} functional "
                f"points, ours has {ours}, so its concept counts describe another world and "
                "are not comparable level by level; they are shown for reference only."]


def _threshold_lines(by: dict, conditions: list[str], levels=PAPER_LEVELS) -> list[str]:
    head = "| level | " + " | ".join(f"`{c}`: curve [95% CI]; runs (KM) [95% CI], censored"
                                    for c in conditions)
    lines = [head + " |", "|---" * (1 + len(conditions)) + "|"]
    for lev in levels:
        x = level_name(lev)
        cells = []
        for c in conditions:
            a, k, n = (by[(c, f"time_to_{x}{s}")] for s in ("", "_runs", "_runs_censored"))
            cells.append(f"{_fmt_ep(a.value)} [{_fmt_ep(a.ci_low)}, {_fmt_ep(a.ci_high)}]; "
                         f"{_fmt_ep(k.value)} [{_fmt_ep(k.ci_low)}, {_fmt_ep(k.ci_high)}], "
                         f"{int(n.value)}")
        lines.append(f"| {x} % | " + " | ".join(cells) + " |")
    return lines


def _verdict_thresholds(by: dict, a: str, levels=PAPER_LEVELS) -> tuple[list[str], int, int]:
    """Per level: lower, higher or not distinguishable, from the paired interval of the
    difference of the per-run (Kaplan-Meier) medians."""
    out, lower, higher = [], 0, 0
    for lev in levels:
        r = by[(a, f"time_to_{level_name(lev)}_runs_diff")]
        if r.ci_high is not None and r.ci_high < 0:
            verdict, lower = "lower", lower + 1
        elif r.ci_low is not None and r.ci_low > 0:
            verdict, higher = "higher", higher + 1
        else:
            verdict = "not distinguishable (the interval of the difference holds 0)"
        out.append(f"{level_name(lev)} %: {verdict}")
    return out, lower, higher


def _pm(r, digits: int = 2) -> str:
    return f"{r.value:+.{digits}f} [95% CI {r.ci_low:+.{digits}f}, {r.ci_high:+.{digits}f}]"


def claim_section(result, by: dict) -> list[str]:
    """The paper's claim, checked: early reward up, episodes to each threshold down; and the
    target's own final performance not worse."""
    from fconcepts.compare import noninferior
    from fconcepts.transfer_metrics import MARGINS

    d = result.data
    if "hierarchy" not in d or "none" not in d:
        return ["(the claim needs both conditions `none` and `hierarchy`)"]
    n_ep = d["none"]["returns"].shape[1]
    first, last = (episode_window(n_ep, w) for w in ("jumpstart", "final"))
    early, poi = by[("hierarchy", "jumpstart")], by[("hierarchy", "jumpstart_improvement")]
    late = by[("hierarchy", "final_performance_diff")]
    noninf = by[("hierarchy", "final_performance_noninferior")]
    margin = MARGINS["final_performance"]
    per_level, lower, higher = _verdict_thresholds(by, "hierarchy")
    raises = early.ci_low > 0
    lines = [
        f"- Mean return over episodes 1-{first.stop}, paired difference with transfer minus "
        f"without: {_pm(early)} (BCa), paired t-test p {st.format_p(early.p_value)} "
        f"({result.config.runs} paired runs); the transfer run beats its paired `none` run "
        f"in a share {poi.value:.3f} [{poi.ci_low:.3f}, {poi.ci_high:.3f}] of the runs.",
        f"- Final performance (mean return of the last {last.stop - last.start} episodes): "
        f"difference {_pm(late)}, p {st.format_p(late.p_value)}; one-sided 95 % lower bound "
        f"{noninf.value:+.2f} against the margin -{margin:g} (p {st.format_p(noninf.p_holm)}, "
        "Holm): " + ("non-inferior." if noninferior(noninf) else "non-inferiority not shown."),
        "- Episodes to reach each level (per run, Kaplan-Meier medians, transfer against "
        "none): " + "; ".join(per_level) + ".",
        "",
        "**Verdict.** "
        + ("Transfer raises the mean reward in the early episodes"
           if raises else "Transfer does *not* raise the mean reward in the early episodes "
                          "significantly" if early.ci_high >= 0 else
           "Transfer *lowers* the mean reward in the early episodes")
        + f"; it lowers the episodes needed at {lower} of {len(per_level)} levels"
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
    from fconcepts.compare import case_metrics

    # one resampling of the runs for every interval of the report (the levels are fractions
    # of none's curve: without none they are not measured)
    by = {(r.condition, r.metric): r for r in case_metrics(result)}
    has_none = "none" in conditions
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
        *[f"`{c}`: n/a on this case (not run): {why}." for c, why in
          result.not_applicable.items()],
        "",
        "## Source agent", "",
        f"- Learned {cfg.source_episodes} episodes ({src.n_cut} cut at "
        f"{cfg.learner.max_steps} steps).",
        f"- Greedy policy: success rate {src.greedy.success_rate:.3f} (success: "
        f"{world.success_rule}), mean return "
        f"{src.greedy.mean_return:.2f}, mean length {src.greedy.mean_length:.1f} over "
        f"{src.greedy.episodes} episodes; the optimal policy (value iteration): success "
        f"{src.optimal.success_rate:.3f}, mean return {src.optimal.mean_return:.2f}.",
        f"- Functional points: {src.n_points} ({src.n_dropped} states left out: unvisited or "
        f"L = 0); the paper: {paper_points if paper_points else 'not reported'}.",
        "",
        "## Concepts per level", "", *_concepts_table(result), "",
        f"## Episodes to reach x % of max reward{table}", "",
        "Levels are `R0 + x (Rmax - R0)` of the no-transfer run-mean curve (SPEC 8). *Curve*: "
        "the first episode where the run-mean curve reaches the level, with the 95 % "
        "percentile interval of the same figure over 1000 bootstrap resamples of the runs "
        "(levels recomputed in each; widened to the point where the figure is unstable). "
        "*Runs (KM)*: the Kaplan-Meier median of each run's first episode whose "
        f"{SMOOTHING}-episode moving mean reaches the level, the runs that never do censored "
        "(their count last). "
        + ("The paper's numbers for this table did not survive in our copy of the paper, so "
           "they cannot be set beside ours." if table else
           "The paper has no such table for this case."), "",
        *(_threshold_lines(by, conditions) if has_none else
          ["(not measured: the levels are fractions of the curve of `none`, which did not "
           "run)"]), "",
        "## The paper's claim, checked", "", *claim_section(result, by), "",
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

