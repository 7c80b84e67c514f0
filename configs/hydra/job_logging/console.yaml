# Logging of `aldmp-compare`: the project's INFO messages (what it is reading and writing) and
# every library's warnings to stderr, no log file. `quiet=true` leaves warnings and errors only.
version: 1
formatters:
  console:
    format: "%(message)s"
handlers:
  console:
    class: aldmp_torch.commands.StderrHandler  # stderr (the current sys.stderr at each message)
    formatter: console
root:
  level: WARNING
  handlers: [console]
loggers:
  aldmp_torch:
    level: INFO
disable_existing_loggers: false
