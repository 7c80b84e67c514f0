# No tracking: results are printed (and returned) only. For quick checks and tests.
enabled: false
uri: null
artifact_location: null
telemetry: false
