"""The grasp transfer bench's results as one figure, for several hands and sources at once.

    python -m teleop.transfer plot runs/adroit runs/shadow runs/quad16 --out transfer.png

Each folder is one bench's ``--out`` (``teleop.transfer bench``): the rows of its
``runs.jsonl`` (the last of each recording and source, as a resumed bench reads them:
``teleop.transfer.bench_groups``) are summarised per hand and source by
``teleop.transfer.summarise``. The left panel shows, per hand
and source, the share of the grasp recordings lifted on each object split, the share of the
lifted grasps that held at least 4 of ``teleop.grasp_eval``'s 6 disturbances (a bench run with
``--grasp-eval``; none without) and the share of the no-grasp recordings whose object stayed on
the table, each bar labelled with its counts; the right panel the success per object category.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from teleop import TeleopError

# the bars' colours: the lifts in blues, the grasps that held in green, the reaches in grey
COLORS = {
    "lifted, train": "#1f5f99",
    "lifted, test": "#5fa2d6",
    "holding 4 of 6": "#3a9a4a",
    "no-grasp left": "#8c8c8c",
}


def _bars(summary: dict) -> list[tuple[str, int, int]]:
    """(name, count, out of) of each bar of one hand and source."""
    bars = [
        (f"lifted, {split}", s["success"], s["runs"])
        for split, s in sorted(summary["splits"].items(), key=lambda kv: kv[0] != "train")
    ]
    scored = summary["grasp_eval"]["scored"]
    if scored:
        bars.append(("holding 4 of 6", summary["grasp_eval"]["disturbance_4_of_6"], scored))
    ng = summary["no_grasp"]
    if ng["runs"]:
        bars.append(("no-grasp left", ng["stayed_on_table"], ng["runs"]))
    return bars


def plot(summaries: dict[str, dict], out: str | Path) -> Path:
    """The figure of the module docstring for ``summaries`` (``teleop.transfer.summarise``'s
    of each label's rows: ``teleop.transfer.bench_groups``), written atomically to ``out``
    (PNG); its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from estimator.io import atomic_write

    summaries = {label: s for label, s in summaries.items() if s["runs"]}
    if not summaries:
        raise TeleopError("no grasp recording among the rows: nothing to plot")
    bars = [{name: (n, of) for name, n, of in _bars(s)} for s in summaries.values()]
    names = sorted({name for b in bars for name in b}, key=_order)
    categories = sorted({c for s in summaries.values() for c in s["categories"]})
    fig, (left, right) = plt.subplots(
        1,
        2,
        figsize=(7 + 1.1 * len(summaries), 1.6 + 0.45 * max(len(summaries), 4)),
        gridspec_kw={"width_ratios": [1.3, 1]},
    )
    width = 0.8 / len(names)
    y = np.arange(len(summaries))
    for k, name in enumerate(names):
        counts = [b.get(name) for b in bars]
        shares = [np.nan if c is None else c[0] / c[1] for c in counts]
        offset = (k - (len(names) - 1) / 2) * width
        rects = left.barh(y + offset, shares, width, label=name, color=COLORS.get(name))
        labels = ["" if c is None else f"{c[0]}/{c[1]}" for c in counts]
        left.bar_label(rects, labels, padding=2, fontsize=6)
    left.set_yticks(y, list(summaries), fontsize=8)
    left.invert_yaxis()
    left.set_xlim(0, 1.15)
    left.set_xticks(np.linspace(0, 1, 6))
    left.set_xlabel("share")
    left.grid(axis="x", alpha=0.3)
    left.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=len(names))
    left.set_title("grasp transfer", fontsize=9)
    table = np.full((len(summaries), len(categories)), np.nan)
    for i, s in enumerate(summaries.values()):
        for j, c in enumerate(categories):
            if c in s["categories"]:
                cell = s["categories"][c]
                table[i, j] = cell["success_rate"]
                ink = "white" if cell["success_rate"] > 0.85 else "black"  # on the dark greens
                count = f"{cell['success']}/{cell['runs']}"
                right.text(j, i, count, ha="center", va="center", fontsize=6, color=ink)
    right.imshow(table, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    right.set_xticks(range(len(categories)), categories, rotation=40, ha="right", fontsize=7)
    right.set_yticks(y, list(summaries), fontsize=7)
    right.set_title("lifted, per object category", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, lambda f: f.write(buffer.getvalue()))
    return out


def _order(name: str) -> tuple[int, bool, str]:
    """The bars in reading order: the splits' lifts, the holding grasps, the no-grasp runs."""
    group = 0 if name.startswith("lifted") else 1 if name.startswith("holding") else 2
    return group, name != "lifted, train", name
