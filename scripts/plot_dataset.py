"""Plot a few trajectories per class of any configured data set to ``reports/``.

The figure goes to ``reports/<name>_trajectories.png``.

The data set is built from ``configs/dataset/<name>.yaml`` (its ``loader`` node, instantiated
with Hydra), so every configured data set works, real or simulated. Each class gets one panel
showing up to ``--per-class`` trajectories, either as paths in the plane of two coordinates
(``--mode path``; by default the two coordinates that vary most) or as coordinates over time
(``--mode time``).

Examples::

    .venv/bin/python scripts/plot_dataset.py msr_action3d
    .venv/bin/python scripts/plot_dataset.py roag --mode time --per-class 2 --max-classes 6
    .venv/bin/python scripts/plot_dataset.py msr_action3d --set loader.joints=[12,10] --dims 0,1
    .venv/bin/python scripts/plot_dataset.py csv --set loader.path=my_data.csv
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def build(name: str, overrides: list[str]):
    """The TrajectorySet of ``configs/dataset/<name>.yaml`` with dotted ``overrides``."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    config_file = ROOT / "configs" / "dataset" / f"{name}.yaml"
    if not config_file.exists():
        available = sorted(p.stem for p in config_file.parent.glob("*.yaml"))
        sys.exit(f"no config {config_file}; configured data sets: {available}")
    cfg = OmegaConf.merge(OmegaConf.load(config_file), OmegaConf.from_dotlist(overrides))
    return instantiate(cfg.loader, _convert_="all"), str(cfg.get("name", name))


def choose_dims(ts, dims: str) -> list[int]:
    if dims != "auto":
        return [int(d) for d in dims.split(",")]
    if ts.dim < 2:
        return [0]
    flat = np.concatenate(ts.positions, axis=0)
    return sorted(np.argsort(-np.nanvar(flat, axis=0))[:2].tolist())


def plot(
    ts, title: str, out: Path, *, per_class: int, max_classes: int, mode: str, dims: str, seed: int
):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    labels = ts.labels if ts.labels is not None else np.asarray(["all"] * len(ts))
    classes = np.unique(labels)[:max_classes]
    cols = min(5, len(classes))
    rows = math.ceil(len(classes) / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(max(3.2 * cols, 7.0), 2.9 * rows + 0.4), squeeze=False
    )
    chosen = choose_dims(ts, dims)
    if mode == "auto":
        mode = "path" if len(chosen) >= 2 else "time"
    for ax, c in zip(axes.ravel(), classes, strict=False):
        members = np.flatnonzero(labels == c)
        pick = np.sort(rng.choice(members, size=min(per_class, members.size), replace=False))
        for n, i in enumerate(pick):
            p, t = ts[int(i)]
            color = f"C{n % 10}"
            if mode == "path":
                ax.plot(p[:, chosen[0]], p[:, chosen[1]], color=color, lw=1.0, label=ts.ids[i])
                ax.plot(p[0, chosen[0]], p[0, chosen[1]], "o", color=color, ms=3)
            else:
                for j in chosen if dims != "auto" else range(ts.dim):
                    ax.plot(t - t[0], p[:, j], color=color, lw=0.8, alpha=0.9)
        ax.set_title(f"{c} ({members.size})", fontsize=9)
        ax.tick_params(labelsize=7)
        if mode == "path":
            ax.set_xlabel(ts.coord_names[chosen[0]], fontsize=8)
            ax.set_ylabel(ts.coord_names[chosen[1]], fontsize=8)
            ax.set_aspect("equal", adjustable="datalim")
        else:
            ax.set_xlabel("time", fontsize=8)
    for ax in axes.ravel()[len(classes) :]:
        ax.axis("off")
    lengths = ts.lengths
    fig.suptitle(
        f"{title}: {len(ts)} trajectories, {len(np.unique(labels))} classes, "
        f"{lengths.min()}-{lengths.max()} samples (dots: start)",
        fontsize=10,
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="name of a config in configs/dataset/ (e.g. msr_action3d)")
    parser.add_argument("--per-class", type=int, default=3, help="trajectories per class")
    parser.add_argument("--max-classes", type=int, default=20, help="at most this many panels")
    parser.add_argument("--mode", choices=["auto", "path", "time"], default="auto")
    parser.add_argument("--dims", default="auto", help="coordinates to show, e.g. 0,1")
    parser.add_argument("--seed", type=int, default=0, help="which trajectories are drawn")
    parser.add_argument(
        "--out", type=Path, default=None, help="default reports/<name>_trajectories.png"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        help="config override, e.g. loader.joints=[12]",
    )
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    ts, name = build(args.dataset, args.overrides)
    out = args.out or ROOT / "reports" / f"{name}_trajectories.png"
    plot(
        ts,
        name,
        out,
        per_class=args.per_class,
        max_classes=args.max_classes,
        mode=args.mode,
        dims=args.dims,
        seed=args.seed,
    )
    print(f"wrote {out} ({len(ts)} trajectories)")
    return out


if __name__ == "__main__":
    main()
