# Console: warnings only (progress bars and the result table are printed directly);
# the job's log file in the run directory keeps everything from INFO up.
version: 1
formatters:
  simple:
    format: "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stderr
    level: WARNING
  file:
    class: logging.FileHandler
    formatter: simple
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    level: INFO
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
