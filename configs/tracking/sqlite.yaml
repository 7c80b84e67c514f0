# Embedded MLflow store (MLflow 3's default): one SQLite file, artifacts in ./mlruns/<experiment>
# beside it. $MLFLOW_TRACKING_URI, when set, points runs somewhere else instead.
# Browse: mlflow ui --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1
enabled: true
uri: ${oc.env:MLFLOW_TRACKING_URI,sqlite:///mlflow.db}
artifact_location: null  # null: <folder of the SQLite file>/mlruns/<experiment>
telemetry: false
