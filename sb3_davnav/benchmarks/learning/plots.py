"""The learning benchmark's plots: learning curves as PNG (matplotlib, the ``bench`` extra)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_curves"]


def plot_curves(curves: dict[str, list[tuple[int, float]]], path: Path, title: str, xlabel: str, ylabel: str) -> bool:
    """Plot ``curves`` (label -> (x, fraction) points, in percent) as a PNG at ``path``
    (written atomically); False, and a line saying why, without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install 'sb3-davnav[bench]'): no learning-curve PNG")
        return False
    figure, axis = plt.subplots(figsize=(7, 4), dpi=100)
    for label, points in curves.items():
        if points:
            steps, values = zip(*points)
            axis.plot(steps, [100 * v for v in values], marker="o", label=label,
                      linestyle="--" if "unheard" in label else "-")
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.set_ylim(0, 100)
    axis.set_title(title)
    axis.grid(alpha=0.3)
    if any(curves.values()):  # a table of runs without curves (the control) has nothing to label
        axis.legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    figure.savefig(tmp)
    plt.close(figure)
    tmp.replace(path)
    return True

