"""The "Monte Carlo robustness" study of ``pdav reproduce`` (issue 16; not in the paper).

Present when the report's scenario file holds ``[dispersions]`` (a campaign,
``docs/montecarlo.md``): the probability that a vehicle drawn from the dispersions meets the
``[specification]``, its Wilson interval, the pass rate of each criterion, the worst samples
(each a scenario file in the report folder) and the parameters that explain the failures.
Every sentence is built from the campaign's result.
"""

from __future__ import annotations

import functools
from pathlib import Path

from pdav.report.model import Finding, Row, Section
from pdav.report.scenario_text import Commands

__all__ = ["montecarlo_study", "campaign_study", "CampaignStudy", "COST_PER_SIMULATED_S"]

#: seconds of wall time per sample and simulated second, for the progress bar's weights
#: (the default campaign: 256 samples of 4.5 s in ~37 s of CPU on 2 shared cores)
COST_PER_SIMULATED_S = 0.035

#: the p value below which the report names a parameter as explaining the failures
SIGNIFICANCE = 0.05
#: the worst samples' scenario files: flat names, as the report's cache keeps a study's
#: top-level files
WORST_PREFIX = "montecarlo_worst_"


def montecarlo_study(
    campaign, sc, out: Path, progress=None, *, campaign_file: str = "campaign.toml"
) -> Section:
    """Run ``campaign`` (a :class:`pdav.analysis.robustness.campaign.Campaign`) into ``out``."""
    from pdav.analysis.robustness.montecarlo import run_montecarlo, write_montecarlo
    from pdav.plots.montecarlo import write_montecarlo_figures
    from pdav.report.study_files import SCENARIO_FILE, captioned

    res = run_montecarlo(campaign, None, progress=progress)
    data = write_montecarlo(res, out, worst_prefix=WORST_PREFIX)
    write_montecarlo_figures(res, out)
    d = res.to_dict(worst_prefix=WORST_PREFIX)
    lo, hi = res.confidence_interval
    n, k = res.samples, int(res.passed.sum())
    cmd = Commands(campaign_file)("montecarlo", "--samples", str(n), "--seed", str(campaign.settings.seed))
    rows = [Row(q, "-", v) for q, v in res.summary_rows()]
    findings = []
    rates = res.pass_rates
    if rates:
        worst_crit = min(rates, key=rates.__getitem__)
        if rates[worst_crit] < 1.0:
            findings.append(
                Finding(
                    f"The criterion that fails most often is {worst_crit}: it passes in "
                    f"{rates[worst_crit]:.1%} of the {n} drawn vehicles.",
                    "per-criterion pass rates of the campaign",
                    cmd,
                )
            )
    ranking = res.sensitivity
    significant = [r for r in ranking if r["p_value"] < SIGNIFICANCE]
    if k < n and significant:
        top = significant[0]
        findings.append(
            Finding(
                f"Of the dispersed parameters, {top['parameter']} explains the failures best "
                f"(Spearman rho {top['rho']:+.2f} with the utilisation, p = {top['p_value']:.2g}).",
                "rank correlation of each dispersed parameter with the largest metric/limit ratio",
                cmd,
            )
        )
    elif k < n and ranking:
        findings.append(
            Finding(
                f"No dispersed parameter is significantly rank-correlated with the utilisation "
                f"(every p >= {SIGNIFICANCE:g} over {n} samples): the failures are not explained "
                "by one parameter; more samples would narrow this down.",
                "rank correlation of each dispersed parameter with the largest metric/limit ratio",
                cmd,
            )
        )
    intro = (
        f"{n} vehicles drawn from the scenario's dispersions (seed {campaign.settings.seed}) fly its "
        f"manoeuvre; {k} meet the specification: P = {res.probability:.3f}, 95 % Wilson interval "
        f"[{lo:.3f}, {hi:.3f}]. The worst samples are written as scenario files "
        f"({WORST_PREFIX}*.toml) that "
        f"reproduce them; the other sections read {SCENARIO_FILE}, this one the campaign {campaign_file}."
    )
    figures = [
        captioned(out, "montecarlo_metrics.png", "not in the paper", "each metric against its limit"),
        captioned(out, "montecarlo_sensitivity.png", "not in the paper", "the two most sensitive parameters"),
    ]
    return Section(
        key="montecarlo",
        title="Monte Carlo robustness (beyond the paper)",
        intro=intro,
        summary=d,
        rows=rows,
        figures=figures,
        findings=findings,
        files=data,
    )


class CampaignStudy(functools.partial[Section]):
    """:func:`montecarlo_study` bound to a campaign, with what :func:`pdav.report.reproduce`
    reads of a study beside it."""

    #: what else the study's numbers depend on, for its cache key
    cache_salt: str
    #: expected seconds (:func:`pdav.report.studies.study_weights`)
    weight: float


def campaign_study(campaign, campaign_file: str = "campaign.toml") -> CampaignStudy:
    """The study callable for :func:`pdav.report.reproduce`, keyed in the cache by the
    campaign's digest (its dispersions, specification and settings), not only the scenario."""
    study = CampaignStudy(montecarlo_study, campaign, campaign_file=campaign_file)
    s = campaign.settings
    # the digest leaves out the sample count and the file name (the section's text names it)
    study.cache_salt = f"{campaign.digest()}|{s.samples}|{s.worst}|{campaign_file}"
    study.weight = COST_PER_SIMULATED_S * s.samples * campaign.duration  # expected s (study_weights)
    return study
