# A running MLflow tracking server (start one with
# `mlflow server --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000`).
# Override the address with tracking.uri=... or $MLFLOW_TRACKING_URI.
enabled: true
uri: ${oc.env:MLFLOW_TRACKING_URI,http://127.0.0.1:5000}
artifact_location: null  # null: the server's artifact root
telemetry: false
