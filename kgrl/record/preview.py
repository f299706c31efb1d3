"""The page's knowledge preview: what the knowledge makes of a person's demonstrations."""

from __future__ import annotations

import io

import numpy as np


def knowledge_png(know, standard: np.ndarray | None, demos: list[np.ndarray], config) -> bytes:
    """PNG bytes: the demonstrations (thin grey), the stroke to learn (faint), the ProMP mean
    coloured by time stage with its ±2σ band (per axis, drawn as a tube), y up."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5), dpi=80)
    if standard is not None:
        ax.plot(standard[:, 0], standard[:, 1], color="#e0c070", lw=6, alpha=0.5, label="stroke")
    for d in demos:
        ax.plot(d[:, 0], d[:, 1], color="0.6", lw=0.7)
    mean = know.promp.mean()
    sd = np.sqrt(np.maximum(know.promp.var(), 0.0))
    r = 2 * np.sqrt((sd**2).sum(1) / 2)  # the band's half-width, units
    ax.scatter(mean[:, 0], mean[:, 1], s=(2 * r) ** 2 / 4, color="tab:blue", alpha=0.06, lw=0)
    stage = know.stages.step_stage
    ax.scatter(mean[:, 0], mean[:, 1], c=stage % 10, cmap="tab10", s=4, zorder=3)
    ax.set(
        xlim=(0, config.width),
        ylim=(0, config.height),
        aspect="equal",
        title=f"knowledge: ProMP mean ±2σ, {know.stages.n} time stages, {len(demos)} demos",
    )
    ax.legend(loc="upper right", fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


__all__ = ["knowledge_png"]
