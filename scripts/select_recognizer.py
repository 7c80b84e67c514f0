"""How the recommended recognizer's defaults were chosen: nested cross-validation on training data only.

On MSR Action3D (the 557 clean sequences), only the training subjects of the cross-subject
protocol (odd subjects 1, 3, 5, 7, 9) are loaded; the test subjects are never read. The training
set is re-timed with the warps of the ``real_recognition`` experiment (``configs/warp/
recognition.yaml``: the shifted resampling, 2x faster, 2x slower, a 1 s pause, random warps), so
that robustness to re-timing is judged on training subjects too.

Nested, subject-grouped cross-validation: each outer fold holds out one training subject. On the
other four, every view (an ArcLengthResampler + MiniRocket with the ridge head of
:class:`~aldmp_torch.recognition.peers.MiniRocketClassifier`) gets inner out-of-fold scores
(leave one subject out), which a *procedure* uses to build the ensemble: all views of a pool
summed (``all``), the subset with the best inner accuracy (``cv``, the cheapest within one point
for ``cv~1``), or a logistic stacker (``stack``). The ensemble is then fitted on the four
subjects and scored on the held-out one, original and re-timed. So the figures printed say how
well each *procedure* does on subjects it never saw, which is what ``fit`` must do on new data.
The MiniRocket kernels and biases (unsupervised) are fitted once per outer fold on its training
part and shared by the inner folds, to keep the run short.

    PYTHONPATH=$PWD nice -n 10 python scripts/select_recognizer.py              (about 3 CPU-minutes)
    PYTHONPATH=$PWD python scripts/select_recognizer.py --joints hand --seeds 0 1

Prints the (non-nested) out-of-fold accuracy of every view and the nested accuracy of every
procedure, on each test set (% of the training trajectories).
"""

from __future__ import annotations

import argparse
import itertools
import time
import warnings
from pathlib import Path

import numpy as np
import yaml
from sklearn.linear_model import LogisticRegression, RidgeClassifierCV
from sklearn.model_selection import GroupKFold
from sklearn.preprocessing import StandardScaler

from aldmp_torch.datasets.msr_action3d import load_msr_action3d
from aldmp_torch.datasets.warps import warp_set
from aldmp_torch.features.views import ArcLengthResampler
from aldmp_torch.recognition.recognizers import RECOMMENDED_VIEWS

TRAIN_SUBJECTS = [1, 3, 5, 7, 9]
WARP_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "warp" / "recognition.yaml"
POSITION_VIEWS = [n for n, v in RECOMMENDED_VIEWS.items() if v.get("output") != "tangent"]


def warped_sets(ts) -> dict:
    """The training set and its re-timed copies, named like the experiment's test sets."""
    spec = yaml.safe_load(WARP_CONFIG.read_text())
    out = {"original": ts}

    def build(params: dict, **extra):
        params = {k: v for k, v in params.items() if k != "_target_"}
        warped = warp_set(ts, **{**params, **extra})
        assert list(warped.ids) == list(ts.ids), "a warp dropped trajectories"
        return warped

    out["resampled"] = build(spec["reference"])
    for name, params in spec["tests"].items():
        out[name] = build(params)
    sweep = dict(spec["sweep"])
    for s in sweep.pop("strengths"):
        out[f"warped{float(s):g}"] = build(sweep, strength=float(s))
    return out


def _scores(raw: np.ndarray, own: np.ndarray, n_classes: int) -> np.ndarray:
    # min-max normalised per trajectory, as ViewEnsembleClassifier's normalized_scores
    full = np.zeros((raw.shape[0], n_classes))
    lo = raw.min(1, keepdims=True)
    span = raw.max(1, keepdims=True) - lo
    full[:, own] = (raw - lo) / np.where(span > 0, span, 1.0)
    return full


def ridge_scores(F_train, y_train, tests: dict, n_classes: int) -> dict:
    """MiniRocketClassifier's head (scaler + RidgeClassifierCV) on features; scores per test set."""
    scaler = StandardScaler(with_mean=False).fit(F_train)
    head = RidgeClassifierCV(alphas=np.logspace(-3, 3, 10)).fit(scaler.transform(F_train), y_train)
    return {
        k: _scores(head.decision_function(scaler.transform(F)), head.classes_, n_classes)
        for k, F in tests.items()
    }


def choose(inner: dict, y: np.ndarray, pool: list, cost: dict, procedure: str):
    """The views (or the stacker) a procedure builds from inner out-of-fold scores."""
    if procedure == "all":
        return pool, None
    if procedure == "stack":
        meta = LogisticRegression(max_iter=2000).fit(np.hstack([inner[n] for n in pool]), y)
        return pool, meta
    tolerance = 0.01 if procedure == "cv~1" else 0.0
    tried = []
    for k in range(1, len(pool) + 1):
        for subset in itertools.combinations(pool, k):
            acc = float((sum(inner[n] for n in subset).argmax(1) == y).mean())
            tried.append((acc, -sum(cost[n] for n in subset), list(subset)))
    best = max(t[0] for t in tried)
    near = [t for t in tried if t[0] >= best - tolerance - 1e-12]
    return max(near, key=lambda t: (t[1], t[0]) if tolerance > 0 else t[:2])[2], None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", choices=["all", "hand"], default="all")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--n-kernels", type=int, default=2000)
    parser.add_argument("--n-samples", type=int, default=64)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from aeon.transformations.collection.convolution_based import MiniRocket

    joints = "all" if args.joints == "all" else (12,)
    ts = load_msr_action3d(joints=joints, cvpr12_only=True, subjects=TRAIN_SUBJECTS)
    sets = warped_sets(ts)
    names = list(sets)
    y_labels, groups = np.asarray(ts.labels), np.asarray(ts.groups)
    classes = np.unique(y_labels)
    y = np.searchsorted(classes, y_labels)
    C = classes.size
    views = list(RECOMMENDED_VIEWS)
    pools = {"positions": POSITION_VIEWS, "positions+tangents": views}
    procedures = ["all", "cv", "cv~1", "stack"]
    print(
        f"MSR Action3D ({args.joints} joints), {len(ts)} training trajectories of subjects "
        f"{TRAIN_SUBJECTS}; test sets: {', '.join(names)}"
    )
    header = " ".join(f"{n[:9]:>9}" for n in names)
    for seed in args.seeds:
        oof = {v: {k: np.zeros((len(y), C)) for k in names} for v in views}
        nested = {
            (p, q): {k: np.zeros((len(y), C)) for k in names} for p in pools for q in procedures
        }
        chosen = {key: [] for key in nested}
        cost = dict.fromkeys(views, 0.0)
        for outer_train, outer_test in GroupKFold(len(TRAIN_SUBJECTS)).split(y, y, groups):
            inner = {v: np.zeros((outer_train.size, C)) for v in views}
            outer = {}
            for v in views:
                resampler = ArcLengthResampler(args.n_samples, **RECOMMENDED_VIEWS[v])
                resampler.fit(ts.subset(outer_train))
                panel_train = resampler.transform(ts.subset(outer_train)).transpose(0, 2, 1)
                rocket = MiniRocket(n_kernels=args.n_kernels, random_state=seed)
                rocket.fit(np.ascontiguousarray(panel_train))
                F_train = rocket.transform(np.ascontiguousarray(panel_train))
                tic = time.perf_counter()
                F_test = {
                    k: rocket.transform(
                        np.ascontiguousarray(
                            resampler.transform(s.subset(outer_test)).transpose(0, 2, 1)
                        )
                    )
                    for k, s in sets.items()
                }
                cost[v] += time.perf_counter() - tic
                y_tr, g_tr = y[outer_train], groups[outer_train]
                for itr, ite in GroupKFold(len(TRAIN_SUBJECTS) - 1).split(y_tr, y_tr, g_tr):
                    inner[v][ite] = ridge_scores(F_train[itr], y_tr[itr], {"o": F_train[ite]}, C)[
                        "o"
                    ]
                outer[v] = ridge_scores(F_train, y_tr, F_test, C)
                for k in names:
                    oof[v][k][outer_test] = outer[v][k]
            for pool_name, pool in pools.items():
                for q in procedures:
                    subset, meta = choose(inner, y[outer_train], pool, cost, q)
                    chosen[(pool_name, q)].append(subset if meta is None else ["stack"])
                    for k in names:
                        if meta is None:
                            nested[(pool_name, q)][k][outer_test] = sum(outer[n][k] for n in subset)
                        else:
                            nested[(pool_name, q)][k][outer_test] = meta.predict_proba(
                                np.hstack([outer[n][k] for n in pool])
                            )

        def row(scores: dict) -> str:
            return " ".join(f"{100 * (scores[k].argmax(1) == y).mean():9.1f}" for k in names)

        print(f"\nseed {seed}: out-of-fold accuracy of each view (%)")
        print(f"{'view':<44} {header}")
        for v in views:
            print(f"{v:<44} {row(oof[v])}")
        print(f"\nseed {seed}: nested accuracy of each procedure (%)")
        print(f"{'pool / procedure':<44} {header}")
        for (pool_name, q), scores in nested.items():
            print(f"{pool_name + ' / ' + q:<44} {row(scores)}")
        for (pool_name, q), subsets in chosen.items():
            if q in ("cv", "cv~1"):
                print(f"  {pool_name} / {q} chose: " + " | ".join(",".join(s) for s in subsets))


if __name__ == "__main__":
    main()
