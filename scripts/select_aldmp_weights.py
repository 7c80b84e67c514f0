"""AL-DMP weights on their own: settings chosen by grouped cross-validation on training data only.

Issue 12 asks how close the AL-DMP weights themselves (what skill learning and control reuse)
get to the recommended recognizer, and whether the penalised estimator's bandwidth (0.02 L)
holds up under cross-validation. This script searches a small grid of feature settings

- estimator: the default interpolant (``interpolation="spline"``) or ``"penalized"`` with
  ``spline_bandwidth`` in ``--bandwidths`` (a fraction of L),
- ``smoothing`` along arc length (sigma in % of L), ``n_basis``,
- body-centred coordinates (MSR: ``centre="centroid", keep_root=True``),
- extras (``length`` and ``displacement`` appended, or not),

times the classifiers (RBF and linear SVM behind a StandardScaler, C in a small grid), and

1. scores every combination by leave-one-subject-out accuracy on the training subjects
   (LASA has no subjects: stratified 4-fold on the training part),
2. estimates the *selection procedure* by nested CV (each outer fold holds out one training
   subject; the combination is chosen on the others),
3. fits the combination chosen on all training subjects and reports its held-out test accuracy
   once, next to the experiment's current AL-DMP setting (N=15, default estimator, RBF SVM).

Splits are those of the ``real_recognition*`` experiments: MSR Action3D (557 clean sequences)
cross-subject, odd subjects train, even test; LASA a stratified 50 % split, seeds 0, 1, 2.
AL-DMP features are computed per trajectory (nothing is fitted across trajectories), so they are
computed once for all trajectories and cached under ``--cache``; test rows are only touched in
step 3.

    PYTHONPATH=$PWD nice -n 10 python scripts/select_aldmp_weights.py --data msr_all
    PYTHONPATH=$PWD nice -n 10 python scripts/select_aldmp_weights.py --data msr_hand
    PYTHONPATH=$PWD nice -n 10 python scripts/select_aldmp_weights.py --data lasa
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.model_selection import GroupKFold, StratifiedKFold

from aldmp_torch.datasets.lasa import load_lasa
from aldmp_torch.datasets.msr_action3d import load_msr_action3d
from aldmp_torch.features import ALDMPFeatures
from aldmp_torch.recognition.classifiers import make_classifier
from aldmp_torch.recognition.splits import ratio_splits

EXTRAS = ("length", "displacement")
CLASSIFIERS = {"rbf_svm": [1.0, 10.0, 100.0], "linear_svm": [0.01, 0.1, 1.0]}
#: the real_recognition experiment's AL-DMP setting before this script (the baseline row)
BASELINE = {"n_basis": 15, "estimator": "spline", "smoothing": 0.0, "centre": "none"}
#: the feature part of the setting chosen on MSR all joints, in camera coordinates (body-centring
#: is a data set option shared by every method of the experiment): checked on every data set
CANDIDATE = {"n_basis": 15, "estimator": "penalized0.02", "smoothing": 1.0, "centre": "none"}


def load(data: str):
    if data == "msr_all":
        ts = load_msr_action3d(joints="all", cvpr12_only=True)
        centred = load_msr_action3d(
            joints="all", cvpr12_only=True, centre="centroid", keep_root=True
        )
        return {"none": ts, "centroid+root": centred}
    if data == "msr_hand":
        return {"none": load_msr_action3d(cvpr12_only=True)}
    return {"none": load_lasa()}


def splits(data: str, ts) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]]:
    """(name, train index, test index, groups of the train part or None)."""
    if data.startswith("msr"):
        subjects = np.asarray(ts.groups).astype(int)
        train = np.flatnonzero(subjects % 2 == 1)
        test = np.flatnonzero(subjects % 2 == 0)
        return [("cross_subject", train, test, subjects[train])]
    out = []
    for seed in (0, 1, 2):
        ((train, test),) = ratio_splits(np.asarray(ts.labels), [0.5], seed).values()
        out.append((f"r0.5 seed {seed}", np.asarray(train), np.asarray(test), None))
    return out


def feature_settings(data: str, bandwidths: list[float], n_bases: list[int]) -> list[dict]:
    estimators = ["spline"] + [f"penalized{b:g}" for b in bandwidths]
    centres = ["none", "centroid+root"] if data == "msr_all" else ["none"]
    out = []
    for n, est, sm in itertools.product(n_bases, estimators, (0.0, 1.0)):
        out.append({"n_basis": n, "estimator": est, "smoothing": sm, "centre": "none"})
    for est, sm in itertools.product(estimators, (0.0, 1.0)):
        for c in centres[1:]:  # body-centring at the middle n_basis only (keeps the grid small)
            out.append(
                {
                    "n_basis": n_bases[len(n_bases) // 2],
                    "estimator": est,
                    "smoothing": sm,
                    "centre": c,
                }
            )
    return out


def transformer(setting: dict) -> ALDMPFeatures:
    est = setting["estimator"]
    kw = {}
    if est.startswith("penalized"):
        kw = {"interpolation": "penalized", "spline_bandwidth": float(est[len("penalized") :])}
    return ALDMPFeatures(
        n_basis=setting["n_basis"], smoothing=setting["smoothing"], extra=EXTRAS, **kw
    )


def features(data: str, sets: dict, setting: dict, cache: Path) -> np.ndarray:
    """Weights followed by the extras, for every trajectory (cached)."""
    key = hashlib.sha1(json.dumps([data, setting], sort_keys=True).encode()).hexdigest()[:16]
    path = cache / f"{data}_{key}.npy"
    if path.exists():
        return np.load(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        F = transformer(setting).fit_transform(sets[setting["centre"]])
    np.save(path, F)
    return F


def columns(F: np.ndarray, setting: dict, dim: int, extras: bool) -> np.ndarray:
    n_w = setting["n_basis"] * dim
    return F if extras else F[:, :n_w]


def accuracy(kind: str, C: float, F_tr, y_tr, F_te, y_te) -> float:
    clf = make_classifier(kind, C=C)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf.fit(F_tr, y_tr)
        return float(np.mean(clf.predict(F_te) == y_te))


def cv_folds(y, groups, n_splits=4):
    if groups is not None:
        return list(GroupKFold(len(np.unique(groups))).split(y, y, groups))
    return list(StratifiedKFold(n_splits, shuffle=True, random_state=0).split(y, y))


def cv_table(feats: dict, y, groups, folds) -> dict:
    """Pooled out-of-fold accuracy of every (setting, extras, classifier, C), per fold counts."""
    table = {}
    for (si, ex), F in feats.items():
        for kind, Cs in CLASSIFIERS.items():
            for C in Cs:
                hits = []
                for tr, te in folds:
                    hits.append(accuracy(kind, C, F[tr], y[tr], F[te], y[te]) * len(te))
                table[(si, ex, kind, C)] = np.array(hits)
    return table


def retimed_accuracy(setting: dict, extras: bool, kind: str, C: float, F_tr, y_tr, test_set):
    """Accuracy (%) on each re-timed copy of the test set, as ``name value, ...``."""
    from select_recognizer import warped_sets  # same folder: the experiment's warps, one place

    clf = make_classifier(kind, C=C)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clf.fit(F_tr, y_tr)
        for name, ws in warped_sets(test_set).items():
            F = columns(transformer(setting).fit_transform(ws), setting, ws.dim, extras)
            out.append(f"{name} {100 * np.mean(clf.predict(F) == np.asarray(ws.labels)):.1f}")
    return ", ".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", choices=["msr_all", "msr_hand", "lasa"], default="msr_all")
    ap.add_argument("--bandwidths", type=float, nargs="+", default=[0.01, 0.02, 0.05, 0.1])
    ap.add_argument("--n-basis", type=int, nargs="+", default=[10, 15, 20])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/aldmp_weights_cache"))
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument(
        "--retimed",
        action="store_true",
        help="also score the TEST rows on the re-timed test sets of the real_recognition "
        "experiment (configs/warp/recognition.yaml); never used for the choice",
    )
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)

    sets = load(args.data)
    ts = sets["none"]
    y_all = np.asarray(ts.labels)
    settings = feature_settings(args.data, args.bandwidths, args.n_basis)
    t0 = time.perf_counter()
    raw = {i: features(args.data, sets, s, args.cache) for i, s in enumerate(settings)}
    print(
        f"{args.data}: {len(ts)} trajectories, d={ts.dim}; {len(settings)} feature settings "
        f"x extras on/off x {sum(map(len, CLASSIFIERS.values()))} classifiers "
        f"(features {time.perf_counter() - t0:.0f} s)"
    )

    def name(key):
        si, ex, kind, C = key
        s = settings[si]
        return (
            f"N={s['n_basis']:<2} {s['estimator']:<14} smooth={s['smoothing']:g} "
            f"centre={s['centre']:<13} extras={'yes' if ex else 'no ':<3} {kind} C={C:g}"
        )

    for split_name, train, test, groups in splits(args.data, ts):
        y = y_all[train]
        feats = {}
        for i, F in raw.items():
            s = settings[i]
            for ex in (False, True):
                feats[(i, ex)] = columns(F, s, sets[s["centre"]].dim, ex)[train]
        folds = cv_folds(y, groups)
        table = cv_table(feats, y, groups, folds)
        cv_acc = {k: v.sum() / len(y) for k, v in table.items()}
        ranked = sorted(cv_acc, key=lambda k: -cv_acc[k])
        print(
            f"\n== {split_name}: {len(train)} train / {len(test)} test; CV on train "
            f"({'leave one subject out' if groups is not None else 'stratified 4-fold'})"
        )
        print(f"top {args.top} of {len(ranked)} by CV accuracy (%):")
        for k in ranked[: args.top]:
            print(f"  {100 * cv_acc[k]:5.1f}  {name(k)}")
        # best CV row per estimator (is 0.02 L the right bandwidth?)
        print("best CV accuracy per estimator (%):")
        for est in ["spline"] + [f"penalized{b:g}" for b in args.bandwidths]:
            ks = [k for k in ranked if settings[k[0]]["estimator"] == est]
            print(f"  {est:<14} {100 * cv_acc[ks[0]]:5.1f}  ({name(ks[0])})")
        # nested: choose on all training folds but one, score on that one
        nested = 0.0
        picks = []
        for o in range(len(folds)):
            inner = {k: (v.sum() - v[o]) for k, v in table.items()}
            pick = max(inner, key=lambda k: inner[k])
            picks.append(settings[pick[0]]["estimator"])
            nested += table[pick][o]
        print(
            f"nested CV accuracy of the selection procedure: {100 * nested / len(y):.1f} % "
            f"(estimators picked per outer fold: {', '.join(picks)})"
        )

        def best_of(spec: dict, kind: str, ranked=ranked):  # C chosen by the same CV
            return next(
                k
                for k in ranked
                if all(settings[k[0]][f] == v for f, v in spec.items())
                and not k[1]
                and k[2] == kind
            )

        rows = [
            ("CV-chosen", ranked[0]),
            ("baseline (experiment's current)", best_of(BASELINE, "rbf_svm")),
        ]
        rows += [(f"MSR-all candidate, {kind}", best_of(CANDIDATE, kind)) for kind in CLASSIFIERS]
        for label, key in rows:
            si, ex, kind, C = key
            s = settings[si]
            F = columns(raw[si], s, sets[s["centre"]].dim, ex)
            acc = accuracy(kind, C, F[train], y, F[test], y_all[test])
            print(f"TEST {label}: {100 * acc:.1f} %  (CV {100 * cv_acc[key]:.1f} %; {name(key)})")
            if args.retimed:
                print(
                    "     re-timed: "
                    + retimed_accuracy(s, ex, kind, C, F[train], y, sets[s["centre"]].subset(test))
                )


if __name__ == "__main__":
    main()
