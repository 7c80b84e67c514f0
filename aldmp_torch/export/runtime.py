"""Standalone runtime of an ``aldmp-export`` folder: classify trajectories with numpy + onnxruntime.

This file is copied into every export folder as ``aldmp_runtime.py`` and imports nothing but the
standard library, numpy and onnxruntime, so a robot's runtime can classify trajectories without
torch, scikit-learn or this package::

    import aldmp_runtime
    model = aldmp_runtime.load("exported_model/")          # checks every checksum first
    result = model.predict([traj_a, traj_b], timestamps=[t_a, t_b], ids=["a", "b"])
    result.labels, result.scores, result.problems

    python aldmp_runtime.py exported_model/ trajectories.csv [--output predictions.csv]

Input: each trajectory is an array ``(T_i, d)`` of positions (``d`` and the coordinate order as
``manifest["input"]``), optionally with its timestamps ``(T_i,)`` (strictly increasing, in the
unit of the training data); without timestamps the samples are taken as uniform with the step
``manifest["feature"]["dt"]``. Trajectories of different lengths are fine.

Output (:class:`Prediction`): per trajectory the label (None when the trajectory could not be
classified), one score per class (probabilities when ``score_kind == "proba"``, per-class decision
values otherwise; NaN rows for bad trajectories) and a problem description for each bad one. A
bad trajectory never stops the others from being classified.

Folder layout: ``manifest.json`` (classes, feature parameters, input dimensions and units,
package versions, sha256 of every other file and of its own content), ``features.onnx`` (the
feature extractor: positions ``(B, K, d)``, timestamps ``(B, K)``, lengths ``(B,)`` ->
features ``(B, F)``, status ``(B,)``), ``classifier.onnx`` (features -> label, scores) and this
file.

What the checksums protect against
-----------------------------------
:func:`load` refuses a folder whose manifest does not match its ``content_sha256`` or whose
files do not match the sha256 the manifest lists, and every file it opens must be inside the
folder and listed. That detects accidental damage (truncated copies, bit rot, a file replaced
by another export's) and edits of one file. It does not authenticate the export: whoever can
rewrite the files can also rewrite the manifest and its checksums. For authenticity pin the
export by its digest (``load(path, expect_sha256=...)``, ``--expect-sha256``; ``aldmp-export``
prints it), obtained over a channel you trust, or sign the archive.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

try:  # inside the aldmp_torch package the project's exception is used
    from aldmp_torch.errors import ModelError
except ImportError:  # pragma: no cover - the standalone copy

    class ModelError(Exception):
        """The export cannot be used (tampered, incomplete, or data that does not fit it)."""


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST",
    "ModelError",
    "ExportedClassifier",
    "Prediction",
    "load",
    "verify_export",
    "read_listed_file",
    "check_pinned_digest",
    "manifest_digest",
    "sha256_file",
    "per_class_scores",
    "render_problem",
    "check_trajectory",
    "read_long_csv",
    "main",
]

#: Value of ``manifest["format"]``.
FORMAT = "aldmp_torch-export"
#: Version of the folder layout this runtime reads.
FORMAT_VERSION = 1
#: Name of the manifest file.
MANIFEST = "manifest.json"
_DIGEST_KEY = "content_sha256"
_CHUNK = 256  # at most this many trajectories per onnxruntime call
_CHUNK_ELEMENTS = 1 << 25  # bound on batch x samples x resampled points (the graph's temporaries)


# --------------------------------------------------------------------------------------------
# integrity
# --------------------------------------------------------------------------------------------


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def manifest_digest(manifest: dict) -> str:
    """sha256 of the manifest's canonical JSON without its own ``content_sha256`` field."""
    body = {k: v for k, v in manifest.items() if k != _DIGEST_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def verify_export(folder: str | os.PathLike) -> dict:
    """Read ``manifest.json`` of an export folder and check it and every file it lists.

    Returns
    -------
    dict
        The manifest.

    Raises
    ------
    ModelError
        Missing manifest, unknown format or a newer format version, a manifest whose content
        does not match its ``content_sha256``, a listed file that is missing or whose sha256
        differs, or a file name that leaves the folder.
    """
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise ModelError(
            f"{folder} is not an aldmp-export folder: {MANIFEST} is missing; export a model "
            "with `aldmp-export`"
        )
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ModelError(f"{path}: cannot read the manifest ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise ModelError(f"{path}: not an aldmp_torch export manifest (format != {FORMAT!r})")
    version = manifest.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ModelError(
            f"{path}: format_version {version!r} is newer than this runtime reads "
            f"({FORMAT_VERSION}); use the aldmp_runtime.py shipped in the export folder"
        )
    if manifest.get(_DIGEST_KEY) != manifest_digest(manifest):
        raise ModelError(
            f"{path}: the manifest was modified after export (its content does not match "
            f"{_DIGEST_KEY}); re-export the model instead of editing the manifest"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        raise ModelError(f"{path}: the manifest lists no files")
    for name in files:
        target = (folder / str(name)).resolve()
        if Path(str(name)).is_absolute() or folder.resolve() not in target.parents:
            raise ModelError(f"{path}: file name {name!r} points outside the export folder")
        if not target.is_file():
            raise ModelError(f"{folder}: file {name!r} listed in the manifest is missing")
        read_listed_file(folder, files, name)
    return manifest


def read_listed_file(folder: str | os.PathLike, files: dict, name, *, what: str = "file") -> bytes:
    """The bytes of ``name``, a file of a model folder, after checking that it may be used.

    Every file a model opens goes through here: ``name`` must be a relative path inside
    ``folder`` (no absolute path, no ``..``, no link that leads out), listed in ``files``
    (name -> sha256) and its bytes must have that sha256. The bytes that were checked are the
    bytes returned, so the file cannot be swapped between the check and the use.

    Raises
    ------
    ModelError
        Naming the file and what is wrong with it.
    """
    folder = Path(folder)
    if not isinstance(name, str) or not name:
        raise ModelError(f"{folder}: the manifest names the {what} {name!r}, not a file name")
    pure = Path(name)
    if pure.is_absolute() or ".." in pure.parts or name.startswith(("/", "\\")):
        raise ModelError(
            f"{folder}: the manifest names the {what} {name!r}, which is not inside the model "
            "folder; the manifest was tampered with"
        )
    target = (folder / pure).resolve()
    if folder.resolve() not in target.parents:
        raise ModelError(
            f"{folder}: the {what} {name!r} leads outside the model folder (a link?); the "
            "folder was tampered with"
        )
    if not isinstance(files, dict) or name not in files:
        raise ModelError(
            f"{folder}: the {what} {name!r} is not listed with a checksum in the manifest; "
            "the manifest was tampered with"
        )
    try:
        data = target.read_bytes()
    except OSError as exc:
        raise ModelError(f"{folder}: cannot read the {what} {name!r} ({exc})") from None
    actual = hashlib.sha256(data).hexdigest()
    if actual != files[name]:
        raise ModelError(
            f"{folder / name}: checksum mismatch (sha256 {actual[:16]}..., manifest says "
            f"{str(files[name])[:16]}...): the file was modified, swapped or corrupted; "
            "re-export it"
        )
    return data


def check_pinned_digest(manifest: dict, expect_sha256: str | None, where) -> None:
    """Refuse a manifest whose ``content_sha256`` is not the pinned digest (when one is given).

    The digest covers the whole manifest, which lists the sha256 of every file, so pinning it
    pins every file of the export.
    """
    if expect_sha256 is None:
        return
    want = str(expect_sha256).strip().lower()
    got = str(manifest.get(_DIGEST_KEY, ""))
    if not want or got != want:
        raise ModelError(
            f"{where}: the export's digest (content_sha256 {got}) is not the expected "
            f"{want}: this is not the export you pinned"
        )


def _safe_extract(archive: Path, dest: Path) -> Path:
    with zipfile.ZipFile(archive) as zf:
        for info in zf.infolist():
            target = (dest / info.filename).resolve()
            if dest.resolve() not in target.parents and target != dest.resolve():
                raise ModelError(f"{archive}: member {info.filename!r} would leave the folder")
        zf.extractall(dest)
    found = [p.parent for p in dest.rglob(MANIFEST)]
    if len(found) != 1:
        raise ModelError(f"{archive}: expected one {MANIFEST} in the archive, found {len(found)}")
    return found[0]


# --------------------------------------------------------------------------------------------
# pure helpers
# --------------------------------------------------------------------------------------------


def softmax(scores: np.ndarray) -> np.ndarray:
    """Row-wise softmax, shape preserved."""
    z = scores - scores.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def per_class_scores(raw: np.ndarray, n_classes: int, layout: str) -> np.ndarray:
    """Decision values in one column per class, shape (n, n_classes).

    Parameters
    ----------
    raw : ndarray
        Scores as a classifier gives them.
    n_classes : int
    layout : {"per_class", "binary", "binary_negated", "pairwise"}
        ``"binary"``: one column (or a vector), the score of the second class (as scikit-learn's
        ``decision_function``), turned into ``[-s, s]``; ``"binary_negated"``: two columns
        ``[s, -s]`` (skl2onnx's SVC output); ``"pairwise"``: one-vs-one scores of the class
        pairs (0, 1), (0, 2), ..., (1, 2), ... (positive: the first class of the pair wins),
        turned into votes plus a bounded confidence, the transform scikit-learn's SVC applies
        for ``decision_function_shape="ovr"``.
    """
    raw = np.asarray(raw, dtype=np.float64)
    if layout == "per_class":
        return raw.reshape(raw.shape[0], n_classes)
    if layout == "binary":
        s = raw.reshape(raw.shape[0], -1)[:, -1]
        return np.stack([-s, s], axis=1)
    if layout == "binary_negated":
        s = raw[:, 0]
        return np.stack([-s, s], axis=1)
    if layout == "pairwise":
        n = raw.shape[0]
        votes = np.zeros((n, n_classes))
        confidence = np.zeros((n, n_classes))
        col = 0
        for i in range(n_classes):
            for j in range(i + 1, n_classes):
                s = raw[:, col]
                votes[:, i] += s > 0
                votes[:, j] += s <= 0
                confidence[:, i] += s
                confidence[:, j] -= s
                col += 1
        return votes + confidence / (3.0 * (np.abs(confidence) + 1.0))
    raise ModelError(f"unknown score layout {layout!r}")


def postprocess_scores(scores: np.ndarray, post: str) -> np.ndarray:
    """Apply the manifest's score post-processing (``"none"``, ``"softmax"``, ``"softmax_half"``)."""
    if post == "none":
        return scores
    if post == "softmax":
        return softmax(scores)
    if post == "softmax_half":  # binary fallback probabilities: softmax of [-s, s] / 2
        return softmax(scores / 2.0)
    raise ModelError(f"unknown score post-processing {post!r}")


def render_problem(template: str, **fields) -> str:
    """Fill a problem template of the manifest (the grammar of ``aldmp_torch.problems.render``).

    ``<?with|without?>`` parts use the text before ``|`` when all its fields are given, the text
    after it otherwise. Checked against the library's renderer on every template (tests).
    """
    import re
    import string

    given = {k: v for k, v in fields.items() if v is not None}
    out = []
    for i, part in enumerate(re.split(r"<\?(.*?)\?>", template, flags=re.DOTALL)):
        if i % 2:
            present, _, absent = part.partition("|")
            names = [n for _, n, _, _ in string.Formatter().parse(present) if n]
            part = present if all(n in given for n in names) else absent
        out.append(part.format(**given))
    return "".join(out)


def check_trajectory(
    positions: np.ndarray, timestamps: np.ndarray, min_samples: int
) -> tuple[str, dict] | None:
    """The problem of one trajectory as ``(name, fields)``, or None (the library's first checks).

    ``name`` is a member of ``aldmp_torch.problems.Problem``; the manifest holds its template.
    """
    n = positions.shape[0]
    if timestamps.shape[0] != n:
        return "LENGTH_MISMATCH", {"n_positions": n, "n_timestamps": timestamps.shape[0]}
    if n < min_samples:
        return "TOO_FEW_SAMPLES", {"n": n, "min_samples": min_samples}
    if not np.isfinite(positions).all():
        k = int(np.flatnonzero(~np.isfinite(positions).all(axis=1))[0])
        return "NON_FINITE", {"where": f"positions (sample {k})"}
    if not np.isfinite(timestamps).all():
        k = int(np.flatnonzero(~np.isfinite(timestamps))[0])
        return "NON_FINITE", {"where": f"timestamps (sample {k})"}
    steps = np.diff(timestamps)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        fields = {"sample": k, "sample_before": k - 1}
        fields.update(t_now=float(timestamps[k]), t_before=float(timestamps[k - 1]))
        return "NOT_INCREASING", fields
    return None


def pad_batch(
    positions: list[np.ndarray], timestamps: list[np.ndarray], dtype: np.dtype
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Padded ``(B, K, d)``, ``(B, K)``, ``lengths (B,)`` (padding repeats the last sample)."""
    lengths = np.array([p.shape[0] for p in positions], dtype=np.int64)
    k = int(lengths.max())
    d = positions[0].shape[1]
    pos = np.empty((len(positions), k, d), dtype=dtype)
    tim = np.empty((len(positions), k), dtype=dtype)
    for i, (p, t) in enumerate(zip(positions, timestamps, strict=True)):
        n = p.shape[0]
        pos[i, :n], pos[i, n:] = p, p[-1]
        tim[i, :n], tim[i, n:] = t, t[-1]
    return pos, tim, lengths


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------


class Prediction:
    """Labels, per-class scores and problems of one call of :meth:`ExportedClassifier.predict`.

    Attributes
    ----------
    ids : list of str, length n
    labels : list, length n
        Class label of each trajectory, None where it could not be classified.
    scores : ndarray, shape (n, n_classes)
        Probabilities (``score_kind == "proba"``) or decision values, columns ``classes``; NaN
        rows for bad trajectories.
    score_kind : {"proba", "decision"}
    classes : list
    valid : ndarray of bool, shape (n,)
    problems : list of (index, id, reason)
    """

    def __init__(self, ids, labels, scores, score_kind, classes, valid, problems):
        self.ids = ids
        self.labels = labels
        self.scores = scores
        self.score_kind = score_kind
        self.classes = classes
        self.valid = valid
        self.problems = problems

    def rows(self) -> list[dict]:
        """One dict per trajectory: ``trajectory_id, label, valid, problem, <kind>.<class>...``."""
        reasons = {i: r for i, _, r in self.problems}
        out = []
        for i, tid in enumerate(self.ids):
            row = {
                "trajectory_id": tid,
                "label": self.labels[i],
                "valid": bool(self.valid[i]),
                "problem": reasons.get(i, ""),
            }
            for j, c in enumerate(self.classes):
                row[f"{self.score_kind}.{c}"] = float(self.scores[i, j])
            out.append(row)
        return out


class ExportedClassifier:
    """An ``aldmp-export`` folder (or ``.zip`` of one) ready to classify trajectories.

    Parameters
    ----------
    path : str or path-like
        The export folder or a zip archive of it.
    verify : bool
        Check the manifest and every file's checksum before loading (default; turn off only for
        folders you just verified). The two graphs are checked in any case: they must be inside
        the folder and listed, and the bytes given to onnxruntime must have the listed sha256.
    providers : list of str, optional
        onnxruntime execution providers (default: CPU).
    expect_sha256 : str, optional
        Pin the export: refuse it unless its ``manifest["content_sha256"]`` is this digest.
    """

    def __init__(self, path, *, verify: bool = True, providers=None, expect_sha256=None):
        import onnxruntime as ort

        path = Path(path)
        self._tmp = None
        if path.is_file() and zipfile.is_zipfile(path):
            self._tmp = tempfile.TemporaryDirectory(prefix="aldmp_export_")
            path = _safe_extract(path, Path(self._tmp.name))
        self.folder = path
        self.manifest = verify_export(path) if verify else json.loads((path / MANIFEST).read_text())
        m = self.manifest
        check_pinned_digest(m, expect_sha256, path)
        # the graphs are read through the listing (inside the folder, checksum of the very
        # bytes used), also with verify=False, which skips only the other files
        files = m.get("files") or {}
        feature_bytes = read_listed_file(path, files, m["feature"]["file"], what="feature graph")
        classifier_bytes = read_listed_file(
            path, files, m["classifier"]["file"], what="classifier graph"
        )
        self.classes = list(m["classes"]["values"])
        self.n_dims = int(m["input"]["n_dims"])
        self.coord_names = list(m["input"]["coord_names"])
        self.feature = m["feature"]
        self.score_kind = m["classifier"]["score_kind"]
        options = ort.SessionOptions()
        options.log_severity_level = 3
        providers = providers or ["CPUExecutionProvider"]
        self._features = ort.InferenceSession(feature_bytes, options, providers=providers)
        self._classifier = ort.InferenceSession(classifier_bytes, options, providers=providers)
        self._status = {int(k): v for k, v in m["feature"]["status_codes"].items()}
        self._problems = dict(m["feature"].get("problems", {}))  # name -> {code, template}

    def _reason(self, name: str, **fields) -> str:
        """The library's wording of a problem, from the templates in the manifest."""
        entry = self._problems.get(name)
        if entry is None:  # an export written before the templates were shipped
            return name.lower().replace("_", " ")
        return render_problem(entry["template"], **fields)

    def _check_dims(self, positions: list[np.ndarray]) -> None:
        dims = sorted({p.shape[1] for p in positions})
        if dims != [self.n_dims]:
            raise ModelError(
                f"the model was trained on {self.n_dims}-dimensional trajectories "
                f"({', '.join(self.coord_names)}), got {dims} dimension(s); pass the same "
                "coordinates in the same order"
            )

    def features(self, positions, timestamps, lengths) -> tuple[np.ndarray, np.ndarray]:
        """Run the feature graph on a padded batch: features (B, F) and status codes (B,)."""
        dtype = np.dtype(self.feature["dtype"])
        feats, status = self._features.run(
            None,
            {
                "positions": np.ascontiguousarray(positions, dtype=dtype),
                "timestamps": np.ascontiguousarray(timestamps, dtype=dtype),
                "lengths": np.ascontiguousarray(lengths, dtype=np.int64),
            },
        )
        return np.asarray(feats, dtype=np.float64), np.asarray(status)

    def classify_features(self, features: np.ndarray) -> tuple[list, np.ndarray]:
        """Labels and per-class scores (n, n_classes) of feature rows (all finite)."""
        c = self.manifest["classifier"]
        inputs = {c["input_name"]: np.ascontiguousarray(features, dtype=c["input_dtype"])}
        names = [o.name for o in self._classifier.get_outputs()]
        outputs = dict(zip(names, self._classifier.run(None, inputs), strict=True))
        raw = outputs[c["score_output"]]
        scores = per_class_scores(raw, len(self.classes), c["score_layout"])
        scores = postprocess_scores(scores, c.get("score_postprocess", "none"))
        if c.get("label_output"):
            index = {str(v): i for i, v in enumerate(self.classes)}
            labels = [self.classes[index[str(v)]] for v in outputs[c["label_output"]].tolist()]
        else:
            labels = [self.classes[int(i)] for i in np.argmax(scores, axis=1)]
        return labels, scores

    def predict(self, trajectories, timestamps=None, ids=None) -> Prediction:
        """Classify trajectories; bad ones are reported, the others classified.

        Parameters
        ----------
        trajectories : sequence of array-like, each (T_i, d), or an array (n, T, d)
        timestamps : sequence of array-like (T_i,), optional
            None: uniform samples with step ``manifest["feature"]["dt"]``.
        ids : sequence of str, optional
            Names used in problems and results (default ``"0", "1", ...``).

        Returns
        -------
        Prediction

        Raises
        ------
        ModelError
            When the trajectories do not have the model's dimension.
        """
        positions = [np.asarray(p, dtype=np.float64) for p in trajectories]
        positions = [p.reshape(-1, 1) if p.ndim == 1 else p for p in positions]
        n = len(positions)
        ids = [str(i) for i in range(n)] if ids is None else [str(i) for i in ids]
        if len(ids) != n:
            raise ModelError(f"got {n} trajectories but {len(ids)} ids")
        if n == 0:
            return Prediction(
                [],
                [],
                np.zeros((0, len(self.classes))),
                self.score_kind,
                self.classes,
                np.zeros(0, bool),
                [],
            )
        self._check_dims(positions)
        dt = float(self.feature["dt"])
        if timestamps is None:
            times = [np.arange(p.shape[0], dtype=np.float64) * dt for p in positions]
        else:
            times = [np.asarray(t, dtype=np.float64).reshape(-1) for t in timestamps]
            if len(times) != n:
                raise ModelError(f"got {n} trajectories but {len(times)} timestamp arrays")
        problems: list[tuple[int, str, str]] = []
        good: list[int] = []
        min_samples = int(self.feature["min_samples"])
        for i, (p, t) in enumerate(zip(positions, times, strict=True)):
            found = check_trajectory(p, t, min_samples)
            if found is None:
                good.append(i)
            else:
                problems.append((i, ids[i], self._reason(found[0], **found[1])))
        scores = np.full((n, len(self.classes)), np.nan)
        labels: list = [None] * n
        valid = np.zeros(n, dtype=bool)
        dtype = np.dtype(self.feature["dtype"])
        order = sorted(good, key=lambda i: positions[i].shape[0])  # little padding per chunk
        feature_rows: dict[int, np.ndarray] = {}
        resample = int(self.feature.get("n_resample_points", 128))
        start = 0
        while start < len(order):
            longest = positions[order[min(start + _CHUNK, len(order)) - 1]].shape[0]
            size = max(1, min(_CHUNK, _CHUNK_ELEMENTS // max(1, longest * resample)))
            chunk = order[start : start + size]
            start += size
            pos, tim, lengths = pad_batch(
                [positions[i] for i in chunk], [times[i] for i in chunk], dtype
            )
            feats, status = self.features(pos, tim, lengths)
            for row, i in enumerate(chunk):
                code = int(status[row])
                if code != 0:
                    problems.append((i, ids[i], self._status.get(code, f"status {code}")))
                elif not np.isfinite(feats[row]).all():
                    problems.append((i, ids[i], self._reason("NON_FINITE_FEATURES")))
                else:
                    feature_rows[i] = feats[row]
        if feature_rows:
            rows = sorted(feature_rows)
            got_labels, got_scores = self.classify_features(
                np.stack([feature_rows[i] for i in rows])
            )
            for k, i in enumerate(rows):
                labels[i] = got_labels[k]
                scores[i] = got_scores[k]
                valid[i] = True
        problems.sort(key=lambda p: p[0])
        return Prediction(ids, labels, scores, self.score_kind, self.classes, valid, problems)


def load(path, *, verify: bool = True, providers=None, expect_sha256=None) -> ExportedClassifier:
    """Load an export folder (or zip); see :class:`ExportedClassifier`.

    ``expect_sha256``: the export's digest (``manifest["content_sha256"]``, printed by
    ``aldmp-export``); a folder with any other content is refused.
    """
    return ExportedClassifier(path, verify=verify, providers=providers, expect_sha256=expect_sha256)


# --------------------------------------------------------------------------------------------
# long-format CSV and the command line
# --------------------------------------------------------------------------------------------


def read_long_csv(
    path, coord_names, *, id_column: str = "trajectory_id", time_column: str = "t"
) -> tuple[list[str], list[np.ndarray], list[np.ndarray] | None, list[tuple[str, str]]]:
    """Read a long-format CSV (one row per sample) with the standard library.

    Returns
    -------
    ids, positions, timestamps (None without a time column), problems
        ``problems`` are ``(id, reason)`` for rows with unreadable numbers; those trajectories
        are left out.
    """
    if str(path).lower().endswith((".parquet", ".pq", ".c3d")):
        raise ValueError(
            f"{path}: the standalone runtime reads long-format CSV only (it needs nothing but "
            "numpy and onnxruntime); convert the file, or use aldmp-predict"
        )
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        missing = [c for c in [id_column, *coord_names] if c not in header]
        if missing:
            raise ModelError(
                f"{path}: missing column(s) {missing}; the model needs {id_column!r} and the "
                f"coordinates {list(coord_names)} (file has {header})"
            )
        has_t = time_column in header
        rows: dict[str, list[list[float]]] = {}
        bad: dict[str, str] = {}
        for line, rec in enumerate(reader, start=2):
            tid = rec[id_column]
            try:
                values = [float(rec[c]) for c in coord_names]
                values.append(float(rec[time_column]) if has_t else math.nan)
            except (TypeError, ValueError):
                bad.setdefault(tid, f"row {line}: non-numeric value")
                continue
            rows.setdefault(tid, []).append(values)
    ids, positions, times, problems = [], [], [], []
    for tid, values in rows.items():
        if tid in bad:
            continue
        arr = np.asarray(values, dtype=np.float64)
        ids.append(tid)
        positions.append(arr[:, :-1])
        times.append(arr[:, -1])
    problems = [(tid, reason) for tid, reason in bad.items()]
    return ids, positions, times if has_t else None, problems


def main(argv=None) -> int:
    """``python aldmp_runtime.py EXPORT_DIR DATA.csv [--output OUT.csv]``."""
    import argparse

    parser = argparse.ArgumentParser(description="Classify long-format CSV trajectories.")
    parser.add_argument("export", help="export folder (or .zip)")
    parser.add_argument("data", help="CSV: trajectory_id, t (optional), coordinate columns")
    parser.add_argument("--output", help="write the predictions to this CSV instead of stdout")
    parser.add_argument(
        "--expect-sha256",
        metavar="DIGEST",
        help="refuse the export unless its digest (manifest content_sha256, printed by "
        "aldmp-export) is DIGEST: pins every file of it",
    )
    args = parser.parse_args(argv)
    try:
        model = load(args.export, expect_sha256=args.expect_sha256)
        ids, positions, times, read_problems = read_long_csv(args.data, model.coord_names)
        result = model.predict(positions, times, ids)
    except (ModelError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = result.rows() + [
        {"trajectory_id": tid, "label": None, "valid": False, "problem": reason}
        for tid, reason in read_problems
    ]
    fields = list(rows[0]) if rows else ["trajectory_id", "label", "valid", "problem"]
    out = open(args.output, "w", newline="") if args.output else sys.stdout
    try:
        writer = csv.DictWriter(out, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)
    finally:
        if args.output:
            out.close()
    for _, tid, reason in result.problems:
        print(f"trajectory {tid!r}: {reason}", file=sys.stderr)
    for tid, reason in read_problems:
        print(f"trajectory {tid!r}: {reason}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
