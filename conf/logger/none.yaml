# No logger: no _target_, nothing is built (plots and videos still go to files).
save_dir: null
