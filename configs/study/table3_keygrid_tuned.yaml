# Table III on the Key-Grid pipeline with every method's constants chosen by the tuning study tune_keygrid (issue
# 37): each method value runs the configuration its tuning.json chose for the cell's task, on seeds the tuning never
# used (seeds overlapping the tuning's are refused).
#   python tools/study.py study=table3_keygrid_tuned study.tuned=<the tune_keygrid study directory>
name: table3_keygrid_tuned
axes:
  task: [slit_open, square_grab, letter_shape]
  method: [ppc, gmlc, gdoom]
tuned: null  # required: study.tuned=<the tune_keygrid study directory> (its tuning.json); without it the study is refused
seeds: 20
seed: 100
overrides: [experiment=keygrid_paper_ppc, +task.env_kwargs.fem_time_budget_s=30]
