name: none
save_dir: null
