"""Elasticities of the ESπ2 optimum by implicit differentiation, checked by exact re-optimisation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._plot import new_figure
from ..tuning import SENSITIVITY_BASE, SENSITIVITY_PARAMS, optimum_sensitivity, reoptimised
from ._common import Artifact, StudyContext, markdown, save


def fig_sensitivity(ctx: StudyContext, out: Path) -> Artifact:
    """Elasticities of the ESπ2 optimum (implicit differentiation), checked by re-optimisation."""
    opt = ctx.optima()[2].best
    sens = optimum_sensitivity(2, opt.z)
    names = list(SENSITIVITY_PARAMS)
    h = 1e-3
    checked = ["M", "Kv"] if ctx.quick else names
    fd = {}
    changes = [{k: SENSITIVITY_BASE[k] * math.exp(sign * h)} for k in checked for sign in (1, -1)]
    results = reoptimised(2, opt.z, changes)  # one batch of 4 problems per two parameters
    for i, k in enumerate(checked):
        (zp, Jp), (zm, Jm) = results[2 * i], results[2 * i + 1]
        fd[k] = ((math.log(Jp) - math.log(Jm)) / (2 * h), (zp - zm) / (2 * h))
    fig, ax = new_figure(1, 3, figsize=(12, 4), sharey=True)
    labels = ["‖·‖∞*", "X*", "m*/M"]
    series = [sens["dlogJ"], sens["dz"][0], sens["dz"][1]]
    order = np.argsort(-np.abs(sens["dlogJ"]))
    for a, lab, s in zip(ax, labels, series, strict=True):
        a.barh([names[i] for i in order], s[order], color=["tab:red" if x < 0 else "tab:blue" for x in s[order]])
        a.set_title(f"elasticity of {lab}")
        a.set_xlabel("(∂y/∂p)(p/y) [-]")
        a.grid(alpha=0.3, axis="x")
    fig.suptitle("Sensitivity of the certified ESπ2 optimum (implicit differentiation of the KKT system)", y=1.03)
    f = save(ctx, fig, out, "sensitivity_espi2")
    rows = []
    for i, k in enumerate(names):
        row = [k, sens["dlogJ"][i], sens["dz"][0][i], sens["dz"][1][i]]
        if k in fd:
            row += [fd[k][0], fd[k][1][0], fd[k][1][1]]
        else:
            row += ["—", "—", "—"]
        rows.append(row)
    table = markdown(["p", "ε(‖·‖∞*)", "ε(X*)", "ε(m*)", "FD ε(‖·‖∞*)", "FD ε(X*)", "FD ε(m*)"], rows)
    data = {
        "implicit": {k: (sens["dlogJ"][i], sens["dz"][0][i], sens["dz"][1][i]) for i, k in enumerate(names)},
        "fd": {k: (fd[k][0], fd[k][1][0], fd[k][1][1]) for k in fd},
    }
    return Artifact(
        "sensitivity",
        "Gradient sensitivity of the ESπ2 optimum",
        f,
        table,
        data=data,
        captions={
            "sensitivity_espi2": "Elasticities (∂y/∂p)(p/y) of the certified ESπ2 optimum's objective and "
            "parameters to each problem parameter p, from implicit differentiation of the KKT system (red: negative)."
        },
        table_captions=[
            "The elasticities by implicit differentiation, and by central differences of exact re-optimisations at "
            "p·e^(±10⁻³) where computed (quick mode: M and K_V only)."
        ],
        summary=f"active grid constraints at {sens['active_frequencies']} rad/s, "
        f"multipliers λ = {np.round(sens['lambda'], 5)}; FD: exact re-optimisation at p·e^(±1e-3)",
    )
