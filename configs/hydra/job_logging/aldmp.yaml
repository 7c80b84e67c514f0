# Logging of `aldmp-run` jobs. The library logs through `logging` (loggers `aldmp_torch.*`):
# INFO and up of the project's loggers, WARNING and up of every other library, to stderr and to
# the job's log file `<run dir>/cli.log`. `quiet=true` leaves only warnings and errors on stderr
# (the log file keeps everything); `hydra.verbose=true` (all loggers) or
# `hydra.verbose=aldmp_torch` (the project's) adds DEBUG messages to both.
version: 1
formatters:
  console:
    format: "%(message)s"
  file:
    format: "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"
handlers:
  console:
    class: aldmp_torch.commands.StderrHandler  # stderr (the current sys.stderr at each message)
    formatter: console
  file:
    class: logging.FileHandler
    formatter: file
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: WARNING
  handlers: [console, file]
loggers:
  aldmp_torch:
    level: INFO
disable_existing_loggers: false
