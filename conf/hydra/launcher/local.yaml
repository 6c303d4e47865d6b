# Local parallel multirun: python run.py -m hydra/launcher=local ...
defaults:
  - joblib
n_jobs: 2
