"""Standalone export: the traceable feature graph, ONNX parity, manifest and checksums."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings
import zipfile

import numpy as np
import pytest
import torch
from export_samples import tiny_set
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.datasets import TrajectorySet
from aldmp_torch.errors import ModelError
from aldmp_torch.export import TrajectoryClassifier
from aldmp_torch.export.mlflow_model import save_model
from aldmp_torch.export.runtime import MANIFEST, load, manifest_digest, pad_batch
from aldmp_torch.export.standalone import (
    FeatureGraph,
    export_standalone,
    main,
    spd_solve,
    spline_tangents_scan,
    synthetic_trajectories,
)
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures
from aldmp_torch.primitives._spline import spline_tangents
from aldmp_torch.recognition import make_classifier

DTYPES = (torch.float32, torch.float64)


@pytest.fixture(scope="module")
def train():
    return tiny_set()


@pytest.fixture(scope="module")
def test_set():
    return tiny_set(seed=1)


# --------------------------------------------------------------------------------------------
# traceable linear algebra
# --------------------------------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(
    k=st.integers(4, 80),
    seed=st.integers(0, 2**31 - 1),
    dtype=st.sampled_from(DTYPES),
    spread=st.floats(0.0, 3.0),
)
def test_scan_spline_tangents_match_the_thomas_sweep(k, seed, dtype, spread):
    g = torch.Generator().manual_seed(seed)
    b, d = 6, 3
    # chord lengths spread over several orders of magnitude
    steps = torch.rand(b, k, d, generator=g, dtype=torch.float64) * 10 ** (
        spread * torch.rand(b, k, 1, generator=g, dtype=torch.float64)
    )
    pt = torch.cumsum(steps, dim=1).transpose(1, 2).to(dtype)
    lengths = torch.randint(3, k + 1, (b,), generator=g)
    lengths[0] = k
    diffs = pt[:, :, 1:] - pt[:, :, :-1]
    pair = torch.arange(1, k) < lengths.unsqueeze(1)
    h = torch.where(pair, torch.linalg.vector_norm(diffs, dim=1), torch.zeros(()).to(dtype))
    h = h.clamp_min(torch.finfo(dtype).tiny)
    ref = spline_tangents(diffs, h, lengths)
    got = spline_tangents_scan(diffs, h, lengths)
    valid = (torch.arange(k) < lengths.unsqueeze(1)).unsqueeze(1)
    err = ((got - ref).abs() * valid).max() / ref.abs().max()
    assert float(err) < (1e-5 if dtype == torch.float32 else 1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_spd_solve_matches_torch(dtype):
    g = torch.Generator().manual_seed(1)
    a = torch.rand(5, 7, 7, generator=g, dtype=torch.float64)
    gram = (a @ a.transpose(1, 2) + 0.1 * torch.eye(7)).to(dtype)
    rhs = torch.rand(5, 7, 2, generator=g, dtype=torch.float64).to(dtype)
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    torch.testing.assert_close(
        spd_solve(gram, rhs), torch.linalg.solve(gram, rhs), rtol=tol, atol=tol
    )


# --------------------------------------------------------------------------------------------
# the feature graph (eager) against the library
# --------------------------------------------------------------------------------------------

FEATURES = {
    "aldmp32": lambda: ALDMPFeatures(n_basis=8),
    "aldmp64": lambda: ALDMPFeatures(n_basis=8, dtype="float64"),
    "aldmp_extras": lambda: ALDMPFeatures(
        n_basis=6,
        extra=("speed", "length", "duration", "start", "goal", "displacement"),
        normalize="length",
        smoothing=1.5,
    ),
    "aldmp_adaptive": lambda: ALDMPFeatures(n_basis=6, method="adaptive", dtype="float64"),
    "aldmp_penalized": lambda: ALDMPFeatures(n_basis=6, interpolation="penalized"),
    "aldmp_penalized64": lambda: ALDMPFeatures(
        n_basis=6, interpolation="penalized", dtype="float64", scaling="goal"
    ),
    "aldmp_goal": lambda: ALDMPFeatures(n_basis=6, scaling="goal"),
    "dmp": lambda: DMPFeatures(n_basis=8, extra=("duration", "goal"), normalize="length"),
    "dmp64_goal": lambda: DMPFeatures(n_basis=8, dtype="float64", scaling="goal"),
    "bspline": lambda: BSplineFeatures(
        n_basis=8, normalize="translation+length", extra=("duration", "length")
    ),
}


def _ragged_with_bad_ones():
    positions, times = synthetic_trajectories(2, n=16, seed=3)
    positions = positions + [
        np.zeros((12, 2)),  # never moves
        np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]]),  # start == goal (goal scaling)
        np.stack([np.linspace(0, 1, 9), np.linspace(0, 2, 9)], 1),  # short straight line
    ]
    times = times + [np.arange(12.0), np.arange(4.0), np.arange(9.0) * 0.5]
    return positions, times


@pytest.mark.parametrize("name", sorted(FEATURES))
def test_feature_graph_matches_the_library(name):
    transformer = FEATURES[name]()
    positions, times = _ragged_with_bad_ones()
    ts = TrajectorySet(positions, timestamps=times)
    transformer.fit(ts)
    ref, ok, _ = transformer.extract(ts)
    dtype = np.float32 if transformer.dtype == "float32" else np.float64
    pos, tim, lengths = pad_batch(positions, times, dtype)
    with torch.no_grad():
        got, status = FeatureGraph(transformer)(
            torch.from_numpy(pos), torch.from_numpy(tim), torch.from_numpy(lengths)
        )
    got, status = got.numpy(), status.numpy()
    np.testing.assert_array_equal(status == 0, ok)
    # (the library marks a never-moving path valid for B-splines; its length-normalised
    # features are not finite, in both)
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
    ok = ok & np.isfinite(ref).all(axis=1)
    # float64: the adaptive method's normal equations (ridge 1e-8) are solved without
    # pivoting in the graph, with LU in the library: agreement to ~cond * eps
    tol = 2e-5 if dtype == np.float32 else (1e-7 if "adaptive" in name else 1e-11)
    scale = np.abs(ref[ok]).max()
    np.testing.assert_allclose(got[ok], ref[ok], rtol=0, atol=tol * scale)
    assert (~np.isfinite(got[~ok])).any(axis=1).all()


# --------------------------------------------------------------------------------------------
# export parity
# --------------------------------------------------------------------------------------------

EXPORTS = {
    "aldmp_linear_svm": (lambda: ALDMPFeatures(n_basis=6), "linear_svm", {}),
    "aldmp_penalized_svm": (
        lambda: ALDMPFeatures(n_basis=6, interpolation="penalized"),
        "linear_svm",
        {},
    ),
    "dmp_rbf_proba": (lambda: DMPFeatures(n_basis=6), "rbf_svm", {"with_proba": True, "cv": 3}),
    "bspline_logreg": (lambda: BSplineFeatures(n_basis=6), "logreg_torch", {}),
    "dmp_mlp": (
        lambda: DMPFeatures(n_basis=6),
        "mlp_torch",
        {"hidden_layer_sizes": [8], "max_iter": 30},
    ),
}


#: Exports of a feature configuration no other test exports (each takes about a minute with the
#: torch exporter; tests/conftest.py exports a configuration once per session).
SLOW_EXPORTS = {"aldmp_penalized_svm"}


@pytest.fixture(
    scope="module",
    params=[
        pytest.param(name, marks=pytest.mark.slow) if name in SLOW_EXPORTS else name
        for name in sorted(EXPORTS)
    ],
)
def exported(request, train, tmp_path_factory):
    make_features, kind, options = EXPORTS[request.param]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TrajectoryClassifier(make_features(), make_classifier(kind, **options)).fit(train)
    folder = export_standalone(model, tmp_path_factory.mktemp("export") / request.param)
    return model, folder


def test_export_predicts_like_the_model(exported, test_set):
    model, folder = exported
    runtime = load(folder)
    ref = model.predict_trajectories(test_set)
    got = runtime.predict(test_set.positions, test_set.timestamps, test_set.ids)
    assert got.valid.all() and got.score_kind == ref.score_kind
    assert [str(x) for x in got.labels] == [str(x) for x in ref.labels]
    np.testing.assert_allclose(got.scores, ref.scores, rtol=1e-5, atol=1e-6)
    manifest = runtime.manifest
    assert manifest["parity"]["labels_identical"]
    assert manifest["classes"]["values"] == list(model.classes_)
    assert manifest["feature"]["params"]["n_basis"] == 6
    assert manifest["input"]["coord_names"] == ["x", "y"]
    assert {"aldmp_torch", "onnxruntime", "torch"} <= set(manifest["versions"])
    assert set(manifest["files"]) == {"features.onnx", "classifier.onnx", "aldmp_runtime.py"}


def test_export_reports_bad_trajectories_by_id(exported, test_set):
    model, folder = exported
    positions = [p.copy() for p in test_set.positions[:5]]
    times = [t.copy() for t in test_set.timestamps[:5]]
    positions[1][4] = np.nan
    times[2][6] = times[2][5]  # time stands still
    positions[3] = positions[3][:2]
    times[3] = times[3][:2]
    ids = list(test_set.ids[:5])
    got = load(folder).predict(positions, times, ids)
    assert list(got.valid) == [True, False, False, False, True]
    assert [tid for _, tid, _ in got.problems] == [ids[1], ids[2], ids[3]]
    ref = model.predict_trajectories(test_set.subset([0, 4]))
    np.testing.assert_allclose(got.scores[[0, 4]], ref.scores, rtol=1e-5, atol=1e-6)
    with pytest.raises(ModelError, match="2-dimensional"):
        load(folder).predict([np.zeros((5, 3))])


def test_onnx_feature_graph_runs_one_trajectory_and_short_batches(exported, test_set):
    """The exporter assumes sizes >= 2 where a size of 1 would broadcast differently; ONNX has
    no such guards: one trajectory, and batches padded to 3, 4 or 5 samples, give the eager
    graph's features and statuses."""
    import onnxruntime as ort

    model, folder = exported
    graph = FeatureGraph(model.features_).eval()
    session = ort.InferenceSession(
        str(folder / "features.onnx"), providers=["CPUExecutionProvider"]
    )
    dtype = np.float32 if model.features_.dtype == "float32" else np.float64
    batches = [(test_set.positions[:1], test_set.timestamps[:1])]
    for k in (3, 4, 5):
        batches.append(
            ([p[:k] for p in test_set.positions[:3]], [t[:k] for t in test_set.timestamps[:3]])
        )
    for positions, times in batches:
        pos, tim, lengths = pad_batch(positions, times, dtype)
        got, status = session.run(None, {"positions": pos, "timestamps": tim, "lengths": lengths})
        with torch.no_grad():
            ref, ref_status = graph(*map(torch.from_numpy, (pos, tim, lengths)))
        np.testing.assert_array_equal(status, ref_status.numpy())
        tol = 1e-5 if dtype == np.float32 else 1e-10
        scale = max(np.nanmax(np.abs(ref.numpy()), initial=0.0), 1.0)
        np.testing.assert_allclose(got, ref.numpy(), rtol=0, atol=tol * scale)


def test_float64_constants_of_the_graph_are_not_rounded_to_float32(exported):
    """The operator library builds scalar constants in float32 and casts them: 1e-300 (the
    floor of the scans' rescaling) would become 0 in the float64 DMP graph. Ours keeps them."""
    import onnx
    from onnx import numpy_helper

    model, folder = exported
    if not isinstance(model.features_, DMPFeatures):  # the DMP fit runs in float64
        pytest.skip("float64 constants: the DMP graph")
    graph = onnx.load(str(folder / "features.onnx")).graph
    values = [
        numpy_helper.to_array(a.t)
        for node in graph.node
        if node.op_type == "Constant"
        for a in node.attribute
        if a.name == "value"
    ]
    doubles = [v for v in values if v.dtype == np.float64 and v.size == 1]
    assert any(float(v) == 1e-300 for v in doubles)


def test_export_runs_without_torch_sklearn_or_the_package(exported, tmp_path, test_set):
    model, folder = exported
    csv = tmp_path / "data.csv"
    lines = ["trajectory_id,t,x,y"]
    for tid, p, t in zip(
        test_set.ids[:6], test_set.positions[:6], test_set.timestamps[:6], strict=True
    ):
        lines += [
            f"{tid},{float(t[k])!r},{float(p[k, 0])!r},{float(p[k, 1])!r}" for k in range(len(p))
        ]
    csv.write_text("\n".join(lines) + "\n")
    blocker = (
        "import sys, runpy\n"
        "for name in ('torch', 'sklearn', 'scipy', 'aldmp_torch', 'pandas', 'skops'):\n"
        "    sys.modules[name] = None\n"
        f"sys.argv = ['aldmp_runtime.py', {str(folder)!r}, {str(csv)!r}]\n"
        f"runpy.run_path({str(folder / 'aldmp_runtime.py')!r}, run_name='__main__')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", blocker],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    rows = out.stdout.strip().splitlines()
    assert rows[0].startswith("trajectory_id,label,valid,problem")
    labels = [r.split(",")[1] for r in rows[1:]]
    assert labels == [str(x) for x in model.predict(test_set.subset(np.arange(6)))]


# --------------------------------------------------------------------------------------------
# manifest, checksums, archive, CLI
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_export(train, tmp_path_factory):
    model = TrajectoryClassifier(BSplineFeatures(n_basis=6), make_classifier("linear_svm"))
    model.fit(train)
    base = tmp_path_factory.mktemp("small")
    return model, export_standalone(model, base / "exp", archive=True), base


def _copy(folder, tmp_path):
    import shutil

    return shutil.copytree(folder, tmp_path / "copy")


def test_tampered_files_are_rejected(small_export, tmp_path):
    _, archive, base = small_export
    folder = _copy(base / "exp", tmp_path)
    load(folder)
    onnx_file = folder / "classifier.onnx"
    data = onnx_file.read_bytes()
    onnx_file.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))  # one bit flipped
    with pytest.raises(ModelError, match="checksum mismatch"):
        load(folder)


def test_tampered_manifest_is_rejected(small_export, tmp_path):
    _, _, base = small_export
    folder = _copy(base / "exp", tmp_path)
    manifest = json.loads((folder / MANIFEST).read_text())
    manifest["classes"]["values"] = ["circle", "wave", "reach"]
    (folder / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="modified"):
        load(folder)
    # a checksum edited consistently with the digest still has to match the file
    manifest = json.loads((base / "exp" / MANIFEST).read_text())
    manifest["files"]["features.onnx"] = "0" * 64
    manifest.pop("content_sha256")
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest))
    (folder / "classifier.onnx").write_bytes((base / "exp" / "classifier.onnx").read_bytes())
    with pytest.raises(ModelError, match="features.onnx"):
        load(folder)
    (folder / MANIFEST).unlink()
    with pytest.raises(ModelError, match="manifest.json is missing"):
        load(folder)


def _rewrite_manifest(folder, change):
    manifest = json.loads((folder / MANIFEST).read_text())
    change(manifest)
    manifest.pop("content_sha256")
    manifest["content_sha256"] = manifest_digest(manifest)
    (folder / MANIFEST).write_text(json.dumps(manifest))


def test_graphs_outside_the_folder_or_unlisted_are_refused(small_export, tmp_path):
    """Issue 11: the manifest's feature.file / classifier.file are opened only when they are
    inside the folder, listed, and the bytes used have the listed checksum."""
    _, _, base = small_export
    outside = tmp_path / "elsewhere.onnx"
    outside.write_bytes((base / "exp" / "features.onnx").read_bytes())
    cases = {
        "absolute": (lambda m: m["feature"].update(file=str(outside)), "not inside"),
        "dotdot": (lambda m: m["classifier"].update(file="../elsewhere.onnx"), "not inside"),
        "unlisted": (
            lambda m: (
                m["feature"].update(file="aldmp_runtime.py") or m["files"].pop("aldmp_runtime.py")
            ),
            "not listed",
        ),
    }
    for name, (change, message) in cases.items():
        folder = shutil.copytree(base / "exp", tmp_path / name)
        _rewrite_manifest(folder, change)
        for verify in (True, False):
            with pytest.raises(ModelError, match=message) as info:
                load(folder, verify=verify)
            assert "tampered" in str(info.value)
    # a swapped file (another export's graph under the listed name) fails its checksum, also
    # when the full verification is skipped
    folder = shutil.copytree(base / "exp", tmp_path / "swapped")
    (folder / "features.onnx").write_bytes(outside.read_bytes() + b"\0")
    for verify in (True, False):
        with pytest.raises(ModelError, match="checksum mismatch"):
            load(folder, verify=verify)
    # a link that leads out of the folder
    folder = shutil.copytree(base / "exp", tmp_path / "linked")
    (folder / "features.onnx").unlink()
    (folder / "features.onnx").symlink_to(outside)
    with pytest.raises(ModelError, match="outside"):
        load(folder)


def test_an_export_can_be_pinned_by_its_digest(small_export, tmp_path, test_set):
    _, _, base = small_export
    digest = json.loads((base / "exp" / MANIFEST).read_text())["content_sha256"]
    load(base / "exp", expect_sha256=digest.upper())
    # a forger who rewrites a file and every checksum gets a consistent export, but another
    # digest: the pin refuses it
    folder = shutil.copytree(base / "exp", tmp_path / "forged")
    runtime_file = folder / "aldmp_runtime.py"
    runtime_file.write_text(runtime_file.read_text() + "\n# changed\n")
    from aldmp_torch.export.runtime import sha256_file

    _rewrite_manifest(
        folder, lambda m: m["files"].update({"aldmp_runtime.py": sha256_file(runtime_file)})
    )
    load(folder)  # the checksums cannot tell
    with pytest.raises(ModelError, match="not the export you pinned"):
        load(folder, expect_sha256=digest)
    csv = tmp_path / "data.csv"
    rows = ["trajectory_id,t,x,y"] + [
        f"a,{t},{p[0]},{p[1]}"
        for p, t in zip(test_set.positions[0], test_set.timestamps[0], strict=True)
    ]
    csv.write_text("\n".join(rows) + "\n")
    from aldmp_torch.export.runtime import main as runtime_main

    assert runtime_main([str(base / "exp"), str(csv), "--expect-sha256", digest]) == 0
    assert runtime_main([str(folder), str(csv), "--expect-sha256", digest]) == 2


def test_archive_loads_and_is_checked(small_export, test_set):
    model, archive, _ = small_export
    assert archive.suffix == ".zip" and zipfile.is_zipfile(archive)
    got = load(archive).predict(test_set.positions, test_set.timestamps)
    assert [str(x) for x in got.labels] == [str(x) for x in model.predict(test_set)]


@pytest.mark.parametrize(
    "kind, options, layout",
    [
        ("linear_svm", {}, "binary_negated"),
        ("logreg_torch", {}, "per_class"),
        ("rbf_svm", {"with_proba": True, "cv": 3}, None),
    ],
)
def test_two_classes(train, test_set, tmp_path, kind, options, layout):
    two = train.subset(np.flatnonzero(train.labels != "circle"))
    model = TrajectoryClassifier(DMPFeatures(n_basis=6), make_classifier(kind, **options))
    model.fit(two)
    if layout is None:  # skl2onnx gets binary calibrated SVMs wrong: refused, not exported
        with pytest.raises(ModelError, match="two-class"):
            export_standalone(model, tmp_path / "e")
        assert not (tmp_path / "e").exists()
        return
    runtime = load(export_standalone(model, tmp_path / "e"))
    assert runtime.manifest["classifier"]["score_layout"] == layout
    got = runtime.predict(test_set.positions, test_set.timestamps)
    ref = model.predict_trajectories(test_set)
    assert [str(x) for x in got.labels] == [str(x) for x in ref.labels]
    np.testing.assert_allclose(got.scores, ref.scores, rtol=1e-5, atol=1e-5)


def test_uncalibrated_fallback_probabilities(train, test_set, tmp_path):
    # one training sample of "circle": calibration is impossible, softmax of the decision values
    rows = np.r_[
        np.flatnonzero(train.labels != "circle"), np.flatnonzero(train.labels == "circle")[:1]
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TrajectoryClassifier(
            DMPFeatures(n_basis=6), make_classifier("linear_svm", with_proba=True)
        ).fit(train.subset(rows))
    runtime = load(export_standalone(model, tmp_path / "e"))
    assert runtime.manifest["classifier"]["score_postprocess"] == "softmax"
    got = runtime.predict(test_set.positions, test_set.timestamps)
    ref = model.predict_trajectories(test_set)
    np.testing.assert_allclose(got.scores, ref.scores, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got.scores.sum(axis=1), 1.0)


def test_cli_exports_a_saved_model(small_export, tmp_path, test_set, capsys):
    model, _, _ = small_export
    folder = save_model(model, tmp_path / "saved")
    assert main([str(folder), str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert "exported to" in captured.out and "export verified" in captured.out
    assert "VerifyOutputSizes" not in captured.err + captured.out
    digest = json.loads((tmp_path / "out" / MANIFEST).read_text())["content_sha256"]
    assert f"--expect-sha256 {digest}" in captured.out
    got = load(tmp_path / "out").predict(test_set.positions, test_set.timestamps)
    assert got.valid.all()
    assert main([str(tmp_path / "nothing"), str(tmp_path / "out2")]) == 2
    assert "error:" in capsys.readouterr().err
