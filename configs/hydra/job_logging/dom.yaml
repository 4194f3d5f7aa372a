# dom's logging (Hydra's job_logging group): the tools' messages plain on the console, and the same with time,
# logger and level in <run dir>/<tool>.log (run.log, study.log, train_rl.log, train_perception.log).
version: 1
formatters:
  plain:
    format: '%(message)s'
  stamped:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: plain
    stream: ext://sys.stdout
  file:
    class: logging.FileHandler
    formatter: stamped
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
