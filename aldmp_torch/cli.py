"""Command-line entry points (Hydra apps over ``configs/``).

``aldmp-run``
    Compose ``configs/train.yaml`` with the given overrides and run ``cfg.task``
    (``recognition``: :func:`aldmp_torch.recognition.experiment.run`; ``skills``:
    :func:`aldmp_torch.skills.experiment.run`) inside one MLflow run; ``aldmp-run -m ...`` sweeps,
    with a parent run over the jobs. Examples::

        aldmp-run                                      # default: small offline run
        aldmp-run experiment=paper_sim                 # Sec. 6.1 / Fig. 9
        aldmp-run experiment=paper_real                # Sec. 6.2 / Fig. 10 on MSR Action3D
        aldmp-run -m experiment=paper_real classifier=[linear_svm],[rbf_svm]

``aldmp-compare``
    Read finished runs from the tracking store and write ``reports/<name>/report.md`` with
    tables and figures (:mod:`aldmp_torch.reporting.compare`)::

        aldmp-compare experiments=paper_sim
        aldmp-compare sweep=<sweep id> name=my_sweep

Bad configuration (unknown data set or feature type, a missing data folder, a ratio outside
(0, 1), too few samples per class, ...) ends with one line ``error: ...`` on stderr and exit code
2, never a stack trace.

The config directory is ``$ALDMP_CONFIG_DIR`` when set, else the ``configs/`` shipped inside the
installed package (a wheel), else the ``configs/`` folder of the source checkout.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import hydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from aldmp_torch._resources import package_resource
from aldmp_torch.errors import ALDMPError, ConfigError
from aldmp_torch.runlog import NullLogger

__all__ = [
    "CONFIG_DIR",
    "CONFIG_GROUPS",
    "TASKS",
    "run_main",
    "compare_main",
    "run_task",
    "run_compare",
    "check_overrides",
    "check_run_settings",
    "runs_main",
    "check_keys",
]

log = logging.getLogger(__name__)

#: ``cfg.task`` -> module with ``run(cfg: dict, logger) -> dict[str, float]``.
TASKS: dict[str, str] = {
    "recognition": "aldmp_torch.recognition.experiment",
    "skills": "aldmp_torch.skills.experiment",
}

#: Config groups whose choices are checked before Hydra composes (folder names in ``configs/``).
CONFIG_GROUPS = (
    "dataset",
    "features",
    "classifier",
    "split",
    "warp",
    "peers",
    "tracking",
    "skill",
    "experiment",
)

_GROUP_WORDS = {"features": "feature type", "peers": "peer method", "split": "split protocol"}
_INFO_FLAGS = {"-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info", "-sc"}
_INFO_FLAGS |= {"--shell-completion", "-p", "--package", "--resolve"}


def _find_config_dir() -> str:
    env = os.environ.get("ALDMP_CONFIG_DIR")
    if env:
        return str(Path(env).expanduser().resolve())
    return str(package_resource("configs"))


#: Absolute path of the config directory.
CONFIG_DIR = _find_config_dir()


def _unique_suffix() -> str:
    """Process id and a random part, the same for every call in one process.

    ``${aldmp.unique:}`` in ``hydra.run.dir``: two runs started in the same second get their
    own output folders.
    """
    global _UNIQUE
    if _UNIQUE is None:
        import uuid

        _UNIQUE = f"{os.getpid()}-{uuid.uuid4().hex[:4]}"
    return _UNIQUE


_UNIQUE: str | None = None
if not OmegaConf.has_resolver("aldmp.unique"):
    OmegaConf.register_new_resolver("aldmp.unique", _unique_suffix)


def _fail(message: str) -> NoReturn:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


# --------------------------------------------------------------------------------------------
# checks before composition
# --------------------------------------------------------------------------------------------


def _available(config_dir: Path, group: str) -> list[str]:
    folder = config_dir / group
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.yaml"))


def check_overrides(overrides: Sequence[str], config_dir: str | Path = CONFIG_DIR) -> None:
    """Check the config-group choices among command-line overrides (e.g. ``dataset=foo``).

    Raises
    ------
    ConfigError
        An override that cannot be parsed, or a choice without a YAML file in its group folder
        (the message lists the available ones).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    config_dir = Path(config_dir)
    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as exc:
        raise ConfigError(f"cannot parse the overrides: {exc}") from None
    for override in parsed:
        group = override.key_or_group
        if group not in CONFIG_GROUPS or override.is_delete():
            continue
        if override.is_sweep_override():
            values = list(override.sweep_iterator())
        else:
            values = [override.value()]
        names: list[str] = []
        for value in values:
            names.extend(str(v) for v in (value if isinstance(value, list) else [value]))
        available = _available(config_dir, group)
        for name in names:
            if name in ("null", "None"):
                continue
            if name not in available:
                word = _GROUP_WORDS.get(group, group)
                raise ConfigError(
                    f"unknown {word} {name!r} (no {group}/{name}.yaml in {config_dir}); "
                    f"available: {', '.join(available) or '(none)'}"
                )


#: Mappings whose keys are free-form (names of test sets, classifier parameters, ...): new keys
#: may be added with ``+``. Patterns of dotted paths, ``*`` = one key.
_OPEN_NODES = (
    "classifier.*.params",
    "classifier.*.grid",
    "warp.tests",
    "skill.aldmp",
    "skill.dmp",
    "skill.datasets",
    "skill.datasets.*",
)


def _is_open(path: list[str]) -> bool:
    for pattern in _OPEN_NODES:
        parts = pattern.split(".")
        if len(parts) == len(path) and all(p in ("*", k) for p, k in zip(parts, path, strict=True)):
            return True
    return False


def _target_accepts(node: dict[str, Any], key: str) -> tuple[bool, list[str]]:
    """Whether the callable of a ``_target_`` node takes the keyword ``key``; its parameters."""
    target = node.get("_target_")
    try:
        module, _, name = str(target).rpartition(".")
        function = getattr(importlib.import_module(module), name)
        signature = inspect.signature(function)
    except (ImportError, AttributeError, ValueError, TypeError):
        return True, []  # an unknown target is reported by the build step, with its own message
    params = signature.parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return True, list(params)
    names = [n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL]
    return key in names, names


def _unknown_key_message(path: list[str], depth: int, candidates: Sequence[str]) -> str:
    full = ".".join(path)
    parent = ".".join(path[:depth])
    known = sorted({str(c) for c in candidates if not str(c).startswith("_")})
    close = difflib.get_close_matches(path[depth], known, n=3, cutoff=0.6)
    where = f"{parent}" if parent else "the top level"
    message = f"unknown config key {full!r}"
    if close:
        message += (
            " (did you mean "
            + " or ".join(repr(".".join([*path[:depth], c])) for c in close)
            + "?)"
        )
    return message + f"; {where} has: {', '.join(known) or '(nothing)'}"


def _group_override_strings(parsed: Sequence[Any]) -> list[str]:
    """The config-group choices among parsed overrides, one value of each sweep."""
    out = []
    for override in parsed:
        if override.is_sweep_override():
            value = next(iter(override.sweep_string_iterator()), None)
            if value is None:
                continue
            out.append(f"{'+' if override.is_add() else ''}{override.get_key_element()}={value}")
        else:
            out.append(override.input_line)
    return out


def check_keys(
    overrides: Sequence[str], config_name: str = "train", config_dir: str | Path = CONFIG_DIR
) -> None:
    """Refuse overrides of keys that no config defines, with or without ``+``.

    Hydra refuses ``split.ratio=0.3`` (a typo for ``split.ratios``) but suggests
    ``+split.ratio=0.3``, which it then accepts silently. Here a key must exist after the
    config-group choices are applied, or be a keyword of the ``_target_`` callable of its node,
    or lie in a free-form mapping (:data:`_OPEN_NODES`); ``hydra.*`` keys are left to Hydra.

    Raises
    ------
    ConfigError
        Naming the unknown key, the close matches and the keys its parent has.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    config_dir = Path(config_dir)
    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as exc:
        raise ConfigError(f"cannot parse the overrides: {exc}") from None
    groups = {p.name for p in config_dir.iterdir() if p.is_dir()} if config_dir.is_dir() else set()
    choices, keys = [], []
    for override in parsed:
        head = override.key_or_group.split(".", 1)[0].split("/", 1)[0]
        if head == "hydra" or override.is_delete():
            continue
        if override.key_or_group in groups:
            choices.append(override)
        else:
            keys.append(override)
    if not keys:
        return
    try:
        with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
            base = compose(config_name, overrides=_group_override_strings(choices))
        base = OmegaConf.to_container(base, resolve=False)
    except (HydraException, OmegaConfBaseException):
        return  # the composition itself fails: reported with Hydra's message afterwards
    for override in keys:
        path = override.key_or_group.split(".")
        node: Any = base
        for depth, key in enumerate(path):
            if isinstance(node, dict) and key in node:
                node = node[key]
                continue
            if not isinstance(node, dict):
                break  # below a value: Hydra reports it
            if _is_open(path[:depth]):
                break
            if "_target_" in node:
                accepted, names = _target_accepts(node, key)
                if accepted and depth == len(path) - 1:
                    break
                raise ConfigError(_unknown_key_message(path, depth, [*node, *names]))
            raise ConfigError(_unknown_key_message(path, depth, list(node)))


def _precompose(overrides: Sequence[str], config_name: str, config_dir: str) -> dict[str, Any]:
    """Compose once with Hydra's compose API to turn composition errors into one message."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException

    try:
        with initialize_config_dir(config_dir=config_dir, version_base="1.3"):
            cfg = compose(config_name, overrides=list(overrides))
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except (HydraException, OmegaConfBaseException) as exc:
        message = str(exc).strip().splitlines()
        raise ConfigError(" ".join(line.strip() for line in message if line.strip())) from None


#: Settings of ``train.yaml`` shared by every task: key -> (allowed types, what to write).
_RUN_SETTINGS: dict[str, tuple[tuple[type, ...], str]] = {
    "seed": ((int,), "an integer"),
    "progress": ((bool,), "true or false"),
    "quiet": ((bool,), "true or false"),
    "print_table": ((bool,), "true or false"),
    "model_logging": ((bool,), "true or false"),
    "name": ((str,), "a name"),
    "objective": ((str, type(None)), "a metric name or null"),
}


def check_run_settings(cfg: dict[str, Any]) -> None:
    """Check the top-level settings of ``train.yaml`` (``seed``, ``model_logging``, ...).

    Raises
    ------
    ConfigError
        Naming the key, the value given and what is allowed.
    """
    for key, (types, what) in _RUN_SETTINGS.items():
        if key not in cfg:
            continue
        value = cfg[key]
        ok = isinstance(value, types) and not (bool not in types and isinstance(value, bool))
        if not ok or (key == "name" and not str(value).strip()):
            raise ConfigError(f"{key}={value!r} is not {what}")
    tracking = cfg.get("tracking")
    if isinstance(tracking, dict) and not isinstance(tracking.get("enabled", True), bool):
        raise ConfigError(f"tracking.enabled={tracking['enabled']!r} is not true or false")


def _prepare(argv: Sequence[str], config_name: str, *, check_groups: bool = True) -> None:
    from hydra._internal.utils import get_args_parser

    args, _ = get_args_parser().parse_known_args(list(argv))
    config_dir = args.config_dir or CONFIG_DIR
    if any(a in _INFO_FLAGS or a.split("=", 1)[0] in _INFO_FLAGS for a in argv):
        return
    try:
        if check_groups:
            check_overrides(args.overrides, config_dir)
        check_keys(args.overrides, args.config_name or config_name, config_dir)
        name = args.config_name or config_name
        # a multirun: the shared settings, then each swept value with them (every job's
        # configuration is checked before the sweep's parent run exists)
        variants = [list(args.overrides)] if not args.multirun else _sweep_variants(args.overrides)
        for i, overrides in enumerate(variants):
            plain = _precompose(overrides, name, config_dir)
            if i == 0:  # first the tracking server (seconds), then the rest
                _check_tracking(plain.get("tracking"))
            if check_groups:  # aldmp-run: the task's own checks, before Hydra creates anything
                check_run_settings(plain)
                check = getattr(
                    _task_module(plain.get("task", "recognition")), "check_config", None
                )
                if check is not None:
                    check(plain)
        if args.multirun and check_groups:
            _check_sweep_store(args.overrides, name, config_dir)
    except ALDMPError as exc:
        _fail(str(exc))


def _check_sweep_store(overrides: Sequence[str], config_name: str, config_dir: str) -> None:
    """Before a multirun: a tracking store the chosen launcher's jobs cannot share is refused
    (:func:`aldmp_torch.tracking.check_sweep_store`), with one message."""
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from aldmp_torch import tracking as trk

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
        fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
        with initialize_config_dir(config_dir=config_dir, version_base="1.3"):
            cfg = compose(config_name, overrides=fixed, return_hydra_config=True)
        launcher = OmegaConf.select(cfg, "hydra.launcher._target_")
        tracking = OmegaConf.to_container(cfg.tracking, resolve=True) if "tracking" in cfg else {}
    except (HydraException, OmegaConfBaseException):
        return  # composition errors are reported by Hydra itself, with the sweep values
    trk.check_sweep_store(tracking, launcher)  # type: ignore[arg-type]


def _sweep_variants(overrides: Sequence[str]) -> list[list[str]]:
    """Override lists to check a multirun with: the fixed overrides alone, then with each value
    of each sweep (``a=1,2`` gives ``a=1`` and ``a=2``; not the full product of the sweeps)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    parsed = [(o, parser.parse_override(o)) for o in overrides]
    fixed = [text for text, o in parsed if not o.is_sweep_override()]
    variants = [fixed]
    for _, o in parsed:
        if o.is_sweep_override():
            key = o.get_key_element()
            variants.extend([*fixed, f"{key}={value}"] for value in o.sweep_string_iterator())
    return variants


def _check_tracking(tracking: Any) -> None:
    """Refuse a tracking server that does not answer, in seconds and with one line."""
    tracking = dict(tracking or {}) if isinstance(tracking, dict) else {}
    uri = str(tracking.get("uri") or os.environ.get("MLFLOW_TRACKING_URI") or "")
    if tracking.get("enabled", True) and uri.split(":", 1)[0].lower() in ("http", "https"):
        from aldmp_torch.tracking import check_server

        check_server(uri)


# --------------------------------------------------------------------------------------------
# aldmp-run
# --------------------------------------------------------------------------------------------


def _task_module(task: Any) -> Any:
    if task not in TASKS:
        raise ConfigError(f"task={task!r} is unknown; allowed: {', '.join(TASKS)}")
    try:
        return importlib.import_module(TASKS[task])
    except ImportError as exc:
        raise ConfigError(f"task={task!r} is not available in this installation ({exc})") from None


def _hydra_context() -> dict[str, Any]:
    """Run mode, sweep dir, overrides and output dir of the running Hydra job ({} outside)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return {}
    hc = HydraConfig.get()
    return {
        "multirun": hc.mode == RunMode.MULTIRUN,
        "sweep_dir": str(hc.sweep.dir),
        "output_dir": str(hc.runtime.output_dir),
        "overrides": list(hc.overrides.task),
        "override_dirname": str(hc.job.override_dirname),
        "job_num": hc.job.get("num"),
    }


def run_task(cfg: DictConfig | dict[str, Any], context: dict[str, Any] | None = None) -> Any:
    """Run one composed configuration: validate, open the MLflow run, call the task.

    Parameters
    ----------
    cfg : DictConfig or dict
        The composed configuration (``train.yaml`` and overrides), without ``hydra``.
    context : dict, optional
        Hydra context (:func:`_hydra_context`); taken from the running Hydra job when None.

    Returns
    -------
    float or None
        ``metrics[cfg.objective]`` when ``objective`` is set (for sweepers), else None.

    Raises
    ------
    ConfigError, DataError, ALDMPError
        Bad configuration or data (the CLI turns every ``ALDMPError`` into ``error: ...``).
    """
    try:
        plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    except OmegaConfBaseException as exc:
        raise ConfigError(str(exc).splitlines()[0]) from None
    plain = {k: v for k, v in dict(plain).items() if k != "hydra"}
    context = _hydra_context() if context is None else context
    _apply_verbosity(plain, context)
    module = _task_module(plain.get("task", "recognition"))
    check_run_settings(plain)
    check = getattr(module, "check_config", None)
    if check is not None:
        check(plain)
    tracking = dict(plain.get("tracking") or {})
    if not tracking.get("enabled", True):
        metrics = module.run(plain, NullLogger())
        return _objective(plain, metrics)

    check_data = getattr(module, "check_data", None)
    if check_data is not None:  # data errors before a tracked run is created
        check_data(plain)
    from aldmp_torch import tracking as trk

    parent = None
    if context.get("multirun") or tracking.get(trk.PARENT_KEY):
        parent = trk.read_parent_context(context.get("sweep_dir"), tracking)
    if parent and tracking.get(trk.URI_KEY):
        tracking["uri"] = tracking[trk.URI_KEY]  # the parent's store, as an absolute URI
    for key in (trk.PARENT_KEY, trk.SWEEP_KEY, trk.URI_KEY):
        tracking.pop(key, None)
    name = str(plain.get("name") or "default")
    run_name = name
    if context.get("multirun"):
        run_name = f"{name}#{context.get('job_num')} {context.get('override_dirname', '')}".strip()
    tags = {trk.TAG_ROLE: "job", trk.TAG_TASK: str(plain.get("task", "recognition"))}
    tags["aldmp.dataset"] = str((plain.get("dataset") or {}).get("name", ""))
    if parent:
        tags[trk.TAG_SWEEP] = parent["sweep_id"]
    tags.update(trk.code_version())
    if "git_commit" in tags:
        tags["mlflow.source.git.commit"] = tags["git_commit"]
    from aldmp_torch.export.mlflow_model import log_trajectory_classifier

    with trk.mlflow_run(
        tracking,
        name,
        run_name=run_name[:250],
        parent_run_id=parent["parent_run_id"] if parent else None,
        tags=tags,
        model_logger=log_trajectory_classifier,
    ) as logger:
        params = {k: v for k, v in plain.items() if k != "tracking"}
        logger.log_params(params)
        logger.log_text(OmegaConf.to_yaml(OmegaConf.create(plain)), "config/resolved_config.yaml")
        if context.get("overrides") is not None:
            logger.log_text("\n".join(context["overrides"]) + "\n", "config/overrides.txt")
        if context.get("output_dir"):
            logger.set_tags({"aldmp.output_dir": context["output_dir"]})
        metrics = module.run(plain, logger)
        info = trk.describe_run(logger.client, logger.run_id)
        _link_model_metrics(module, logger, info["models"], metrics)
    info["status"] = logger.client.get_run(logger.run_id).info.status
    print(trk.format_run_summary(info), flush=True)
    return _objective(plain, metrics)


def _link_model_metrics(
    module: Any, logger: Any, models: dict[str, str], metrics: dict[str, float]
) -> None:
    """Log each model's final metrics (mean over seeds) as metrics of the logged model too.

    A recognition model ``<feature>-<classifier>`` gets the final metrics of its feature x
    classifier pair (every split and test set); tasks without ``parse_result_key`` link none.
    """
    parse = getattr(module, "parse_result_key", None)
    if parse is None or not models:
        return
    by_model: dict[str, dict[str, float]] = {}
    for key, value in metrics.items():
        parsed = parse(key)
        if not parsed or parsed.get("stat") != "mean" or "feature" not in parsed:
            continue
        name = f"{parsed['feature']}-{parsed['classifier']}"
        if name in models:
            by_model.setdefault(name, {})[key] = value
    for name, values in by_model.items():
        log.debug("linking %d metrics to the logged model %s", len(values), name)
        logger.log_model_metrics(models[name].removeprefix("models:/"), values)


def _apply_verbosity(plain: dict[str, Any], context: dict[str, Any]) -> None:
    """``quiet=true``: no progress bars, only warnings and errors on the console (the job's
    log file keeps INFO); ``hydra.verbose=true``: the project's DEBUG messages too."""
    package = logging.getLogger("aldmp_torch")
    debug = logging.getLogger().getEffectiveLevel() <= logging.DEBUG
    if debug:
        package.setLevel(logging.DEBUG)  # hydra.verbose=true sets only the root logger
    # MLflow logs through a stderr handler of its own at INFO ("Validating input example ..."),
    # past the job's handlers: hold it to WARNING like every other library (DEBUG with
    # hydra.verbose=true). It reads MLFLOW_LOGGING_LEVEL when imported (a user's value wins).
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "DEBUG" if debug else "WARNING")
    if "mlflow" in sys.modules:
        logging.getLogger("mlflow").setLevel(os.environ["MLFLOW_LOGGING_LEVEL"].upper())
    if not plain.get("quiet", False):
        return
    plain["progress"] = False
    if context:  # a Hydra job: its console handlers (not the log file) keep warnings only
        for handler in logging.getLogger().handlers:
            if isinstance(handler, logging.StreamHandler) and not isinstance(
                handler, logging.FileHandler
            ):
                handler.setLevel(logging.WARNING)


def _objective(cfg: dict[str, Any], metrics: dict[str, float]) -> Any:
    key = cfg.get("objective")
    if not key:
        return None
    if key not in metrics:
        raise ConfigError(
            f"objective={key!r} is not among the final metrics; e.g. {sorted(metrics)[:3]}"
        )
    return metrics[key]


def _guarded(function: Any, *args: Any) -> Any:
    from aldmp_torch.tracking import RunTerminated

    try:
        return function(*args)
    except ALDMPError as exc:  # ConfigError, DataError, InvalidTrajectoryError, ...
        _fail(str(exc))
    except RunTerminated as exc:  # SIGTERM during a tracked run: it was ended KILLED
        print("error: terminated by SIGTERM; the MLflow run was ended as KILLED", file=sys.stderr)
        sys.exit(exc.code)


@hydra.main(config_path=CONFIG_DIR, config_name="train", version_base="1.3")
def _hydra_run(cfg: DictConfig) -> Any:
    return _guarded(run_task, cfg)


def run_main(argv: Sequence[str] | None = None) -> None:
    """Console script ``aldmp-run`` (Hydra app over ``configs/train.yaml``)."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    _prepare(sys.argv[1:], "train")
    _hydra_run()


# --------------------------------------------------------------------------------------------
# aldmp-compare
# --------------------------------------------------------------------------------------------


def run_compare(cfg: DictConfig | dict[str, Any]) -> Path:
    """Write the comparison report of ``configs/compare.yaml`` settings; returns its path."""
    from aldmp_torch.reporting.compare import DEFAULT_REPORT_DIR, compare

    try:
        plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    except OmegaConfBaseException as exc:
        raise ConfigError(str(exc).splitlines()[0]) from None
    if plain.get("quiet", False):
        logging.getLogger("aldmp_torch").setLevel(logging.WARNING)
    tracking = dict(plain.get("tracking") or {})
    path = compare(
        tracking.get("uri"),
        experiments=plain.get("experiments"),
        sweep_id=plain.get("sweep"),
        filter_string=plain.get("filter"),
        name=plain.get("name"),
        output_dir=plain.get("output_dir", DEFAULT_REPORT_DIR),
        metric=plain.get("metric", "accuracy"),
    )
    print(f"report written to {path}")
    return path


@hydra.main(config_path=CONFIG_DIR, config_name="compare", version_base="1.3")
def _hydra_compare(cfg: DictConfig) -> Any:
    return _guarded(run_compare, cfg)


def compare_main(argv: Sequence[str] | None = None) -> None:
    """Console script ``aldmp-compare`` (Hydra app over ``configs/compare.yaml``)."""
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    _prepare(sys.argv[1:], "compare", check_groups=False)
    _hydra_compare()


# --------------------------------------------------------------------------------------------
# aldmp-runs
# --------------------------------------------------------------------------------------------


def runs_main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-runs``: list (and mark) abandoned runs of a tracking store.

    A run whose process was killed (SIGKILL, power loss, a job scheduler's limit) stays RUNNING
    in MLflow for good. Reports leave such runs out; this command finds them (RUNNING, started on
    this host by a process that no longer exists, or older than ``--older-than`` hours) and,
    with ``--mark-abandoned``, ends them as KILLED (their PENDING models become FAILED)::

        aldmp-runs                       # list abandoned runs of sqlite:///mlflow.db
        aldmp-runs --older-than 24 --mark-abandoned
    """
    import argparse

    parser = argparse.ArgumentParser(
        prog="aldmp-runs",
        description="List the abandoned runs of a tracking store (RUNNING, but their process "
        "is gone) and, with --mark-abandoned, end them as KILLED.",
    )
    parser.add_argument("--tracking-uri", help="MLflow store (default $MLFLOW_TRACKING_URI)")
    parser.add_argument("--experiment", nargs="+", help="only these MLflow experiments")
    parser.add_argument(
        "--older-than",
        type=float,
        metavar="HOURS",
        help="also count RUNNING runs started more than HOURS ago (runs of other hosts)",
    )
    parser.add_argument(
        "--mark-abandoned", action="store_true", help="end the runs found as KILLED"
    )
    args = parser.parse_args(argv)
    from aldmp_torch import tracking as trk

    try:
        found = trk.find_abandoned_runs(
            args.tracking_uri, older_than_hours=args.older_than, experiments=args.experiment
        )
        for run in found:
            print(f"{run['run_id']}  {run['experiment']}  {run['run_name']}: {run['reason']}")
        if args.mark_abandoned:
            n = trk.mark_abandoned(args.tracking_uri, [r["run_id"] for r in found])
            print(f"{n} run{'s' if n != 1 else ''} marked KILLED", file=sys.stderr)
        else:
            print(
                f"{len(found)} abandoned run{'s' if len(found) != 1 else ''}"
                + ("; end them with --mark-abandoned" if found else ""),
                file=sys.stderr,
            )
    except ALDMPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    run_main()
