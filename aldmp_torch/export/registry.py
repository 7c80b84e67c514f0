"""Model registry: register a run's trajectory classifier under a name, point aliases at versions.

Works on the embedded SQLite store (``sqlite:///mlflow.db``, MLflow 3's default) and on a
tracking server (``http://host:port``); the store is ``tracking_uri``, else
``$MLFLOW_TRACKING_URI``, else MLflow's default (see :func:`aldmp_torch.tracking.
resolve_tracking_uri`). A registered model is loaded back with
:func:`~aldmp_torch.export.mlflow_model.load_model` (``models:/name@alias``)::

    aldmp-register <run id> --name reach-classifier --alias champion
    aldmp-register --name reach-classifier --alias champion --version 2    # move the alias
    aldmp-register --name reach-classifier --list
    aldmp-predict data.csv --model models:/reach-classifier@champion
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from aldmp_torch.errors import ALDMPError, ConfigError, ModelError

__all__ = [
    "register_model",
    "set_alias",
    "delete_alias",
    "list_versions",
    "load_registered",
    "main",
]


def _client(tracking_uri: str | None) -> Any:
    from aldmp_torch.tracking import make_client

    return make_client(tracking_uri, existing=True)


def register_model(
    source: str,
    name: str,
    *,
    alias: str | None = None,
    tracking_uri: str | None = None,
    model_name: str = "model",
    tags: Mapping[str, str] | None = None,
    description: str | None = None,
) -> dict[str, Any]:
    """Register a logged trajectory classifier as a new version of the registered model ``name``.

    Parameters
    ----------
    source : str
        A run id (its logged model ``model_name``), ``runs:/<run id>/<model name>`` or
        ``models:/<model id>``.
    name : str
        Registered model name (created when missing).
    alias : str, optional
        Alias set to the new version, e.g. ``"champion"`` (moved from any older version).
    tracking_uri : str, optional
    model_name : str
        Name of the logged model within the run.
    tags, description : optional
        Tags of the new version; description of a newly created registered model.

    Returns
    -------
    dict
        ``name``, ``version``, ``alias``, ``model_uri`` (``models:/name/version``), ``source``,
        ``run_id``.

    Raises
    ------
    ModelError
        When the source is not a model logged by aldmp_torch.
    """
    from aldmp_torch.export.mlflow_model import resolve_model_uri
    from aldmp_torch.tracking import import_mlflow, resolve_tracking_uri

    import_mlflow()
    from mlflow.exceptions import MlflowException

    store = resolve_tracking_uri(tracking_uri)
    uri = resolve_model_uri(source, tracking_uri=store, name=model_name)
    client = _client(store)
    model_id = uri[len("models:/") :] if uri.startswith("models:/") else None
    run_id = None
    if model_id is not None and "/" not in model_id and "@" not in model_id:
        try:
            logged = client.get_logged_model(model_id)
        except MlflowException as exc:
            raise ModelError(f"no logged model {model_id!r} in {store} ({exc})") from None
        if logged.model_type != "aldmp_torch.TrajectoryClassifier":
            raise ModelError(
                f"{uri} was not logged by aldmp_torch (model_type {logged.model_type!r})"
            )
        run_id = logged.source_run_id
    else:
        model_id = None
    try:
        client.get_registered_model(name)
    except MlflowException:
        try:
            client.create_registered_model(name, description=description)
        except MlflowException:  # created by another process meanwhile
            client.get_registered_model(name)
    import mlflow

    from aldmp_torch.tracking import use_tracking_uri

    # MLflow resolves a models:/ source through its global tracking URI: point it at the store.
    with use_tracking_uri(mlflow, store):
        version = client.create_model_version(
            name,
            source=uri,
            run_id=run_id,
            tags={str(k): str(v) for k, v in (tags or {}).items()},
            model_id=model_id,
        )
    if alias:
        client.set_registered_model_alias(name, alias, version.version)
    return {
        "name": name,
        "version": str(version.version),
        "alias": alias,
        "model_uri": f"models:/{name}/{version.version}",
        "source": uri,
        "run_id": run_id,
    }


def set_alias(
    name: str, alias: str, version: str | int, *, tracking_uri: str | None = None
) -> None:
    """Point ``alias`` of the registered model ``name`` at ``version``."""
    _client(tracking_uri).set_registered_model_alias(name, alias, str(version))


def delete_alias(name: str, alias: str, *, tracking_uri: str | None = None) -> None:
    """Remove ``alias`` from the registered model ``name``."""
    _client(tracking_uri).delete_registered_model_alias(name, alias)


def list_versions(name: str, *, tracking_uri: str | None = None) -> list[dict[str, Any]]:
    """Versions of a registered model: ``version, aliases, source, run_id, status``, newest first."""
    client = _client(tracking_uri)
    versions = client.search_model_versions(f"name = '{name}'")
    aliases: dict[str, list[str]] = {}
    try:
        for alias, ver in (client.get_registered_model(name).aliases or {}).items():
            aliases.setdefault(str(ver), []).append(alias)
    except Exception:  # noqa: BLE001 - no such model: empty listing
        return []
    out = [
        {
            "version": str(v.version),
            "aliases": sorted(aliases.get(str(v.version), [])),
            "source": v.source,
            "run_id": v.run_id,
            "status": v.status,
        }
        for v in versions
    ]
    return sorted(out, key=lambda r: int(r["version"]), reverse=True)


def load_registered(name: str, alias: str = "champion", *, tracking_uri: str | None = None) -> Any:
    """The :class:`~aldmp_torch.export.TrajectoryClassifier` at ``models:/name@alias``."""
    from aldmp_torch.export.mlflow_model import load_model

    return load_model(f"models:/{name}@{alias}", tracking_uri=tracking_uri)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``aldmp-register``."""
    from aldmp_torch.commands import register_parser

    parser = register_parser()
    args = parser.parse_args(argv)
    try:
        if args.list:
            print(json.dumps(list_versions(args.name, tracking_uri=args.tracking_uri), indent=1))
            return 0
        if args.delete_alias:
            if not args.alias:
                raise ConfigError("--delete-alias needs --alias")
            delete_alias(args.name, args.alias, tracking_uri=args.tracking_uri)
            print(f"removed alias {args.alias!r} of {args.name}")
            return 0
        if args.source is None:
            if not (args.alias and args.version):
                raise ConfigError("give a source to register, or --alias and --version to move")
            set_alias(args.name, args.alias, args.version, tracking_uri=args.tracking_uri)
            print(f"models:/{args.name}@{args.alias} -> version {args.version}")
            return 0
        info = register_model(
            args.source,
            args.name,
            alias=args.alias,
            tracking_uri=args.tracking_uri,
            model_name=args.model_name,
        )
    except ALDMPError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - MlflowException and store errors: one line
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    target = f"models:/{info['name']}@{info['alias']}" if info["alias"] else info["model_uri"]
    print(f"registered {info['source']} as {info['name']} version {info['version']} ({target})")
    return 0
