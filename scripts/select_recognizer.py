"""How the recommended recognizer's defaults were chosen: cross-validation on training data only.

On MSR Action3D (all 20 joints, the 557 clean sequences), only the training subjects of the
cross-subject protocol (odd subjects) are used: subject-grouped 5-fold cross-validation (one fold
a subject) scores every candidate view (an ArcLengthResampler + MiniRocket) and every subset of
views combined by summed min-max normalised scores, for a few settings of the number of arc-length
samples and MiniRocket kernels. The test subjects are never loaded.

    PYTHONPATH=$PWD nice -n 10 python scripts/select_recognizer.py            (about 10 CPU-minutes)
    PYTHONPATH=$PWD python scripts/select_recognizer.py --settings 2000:64   (one setting)

Prints, per setting, the out-of-fold accuracy of every view and the best subsets.
"""

from __future__ import annotations

import argparse
import itertools
import time
import warnings

import numpy as np
from sklearn.pipeline import make_pipeline

from aldmp_torch.datasets.msr_action3d import load_msr_action3d
from aldmp_torch.features.views import ArcLengthResampler
from aldmp_torch.recognition.ensemble import inner_folds, normalized_scores
from aldmp_torch.recognition.peers import MiniRocketClassifier
from aldmp_torch.recognition.recognizers import RECOMMENDED_VIEWS

#: Candidates besides the recommended views: the MSR extremities (head, hands, feet) by index,
#: which needs the skeleton layout (the recommended views do not).
EXTRA_VIEWS = {
    "centred_extremities_root": {
        "joints": [19, 11, 12, 17, 18],
        "centre": "centroid",
        "keep_root": True,
    }
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--settings",
        nargs="+",
        default=["2000:64", "10000:64", "2000:32"],
        help="n_kernels:n_samples pairs",
    )
    parser.add_argument("--top", type=int, default=6, help="best subsets shown per setting")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    train_subjects = [1, 3, 5, 7, 9]
    ts = load_msr_action3d(joints="all", cvpr12_only=True, subjects=train_subjects)
    y, groups = np.asarray(ts.labels), np.asarray(ts.groups)
    classes = np.unique(y)
    y_index = np.searchsorted(classes, y)
    folds = inner_folds(y, groups, 5)
    views = {**RECOMMENDED_VIEWS, **EXTRA_VIEWS}
    print(f"{len(ts)} training trajectories of subjects {train_subjects}, {len(folds)} folds")
    for setting in args.settings:
        n_kernels, n_samples = (int(v) for v in setting.split(":"))
        scores = {}
        for name, params in views.items():
            oof = np.zeros((len(y), classes.size))
            seconds = 0.0
            for train, test in folds:
                model = make_pipeline(
                    ArcLengthResampler(n_samples, **params),
                    MiniRocketClassifier(n_kernels=n_kernels, length=n_samples, random_state=0),
                )
                model.fit(ts.subset(train), y[train])
                start = time.perf_counter()
                oof[test] = normalized_scores(model, ts.subset(test), classes)
                seconds += time.perf_counter() - start
            scores[name] = oof
            acc = (oof.argmax(1) == y_index).mean()
            print(
                f"{n_kernels:>6} kernels {n_samples:>3} samples  {name:<26} out-of-fold "
                f"{100 * acc:5.1f} %  predict {1000 * seconds / len(y):.2f} ms/trajectory"
            )
        ranked = []
        for k in range(1, len(scores) + 1):
            for subset in itertools.combinations(scores, k):
                combined = sum(scores[n] for n in subset)
                ranked.append(((combined.argmax(1) == y_index).mean(), subset))
        ranked.sort(key=lambda r: (-r[0], len(r[1])))
        for acc, subset in ranked[: args.top]:
            print(f"{n_kernels:>6} kernels {n_samples:>3} samples  {100 * acc:5.1f} %  {subset}")


if __name__ == "__main__":
    main()
