"""The loop: one trial (env -> observation -> perception -> features -> filter -> controller -> action -> env),
a run of trials over seeds, and what they write.

* :mod:`.runner`: :func:`run_experiment` (run directories, resume, the door checks), :mod:`.trial` (one trial,
  its :mod:`.callbacks` and :mod:`.phases`), :mod:`.calibration` (the Jacobian probes at a trial's start);
* :mod:`.features`: :class:`FeatureReader` (perception on a cloud), :mod:`.clouds` (cloud preparation, shared with
  collection), :mod:`.input_contract` (what a learned network was trained to read), :mod:`.filters`;
* :mod:`.metrics`, :mod:`.figures`, :mod:`.failures`: a trial's log, its figures, and why a trial fails.
"""
