# The paper table at a glance (python -m experiments.paper_summary): for each scene and
# method, the collected folder under experiments/results/ whose jobs.csv holds its rows,
# the setting label of those rows (jobs.csv's `setting` column) and, where it differs
# from the label, the method's name there (`learned` is ours). Each entry is the latest
# measurement of that method with the scene's current defaults; experiments/README.md
# tells each one's commands, dataset and times.
fluid_pour:
  ours: {results: fp_gradient_clip_2026-12-24, method: learned}          # with the gradient clip (the default since 2026-12-24)
  gt_particles: {results: paper_table_fluid_pour}
  gns: {results: paper_table_fluid_pour}
  gns_inferred: {results: paper_table_fluid_pour_gns_inferred_clip}                 # with the gradient clip it inherits
  nerf_dy: {results: paper_table_fluid_pour_nerf_dy}
fluid_cube_shake:
  ours: {results: delta_ablation_fluid_cube_shake, setting: ablation=none, method: learned}  # 2026-12-24, the clouds gns_inferred's rows use
  gt_particles: {results: fcs_oracle_2026-12-19}                        # retrained 2026-12-19, the same configuration
  gns: {results: paper_table_fluid_cube_shake}
  gns_inferred: {results: paper_table_fluid_cube_shake_gns_inferred}
  nerf_dy: {results: paper_table_fluid_cube_shake_nerf_dy}
granular_push:
  ours: {results: paper_table_granular_push_10_trajectories, setting: scale.trajectories_per_setting=10, method: learned}
  gt_particles: {results: paper_table_granular_push_10_trajectories, setting: dynamics.max_steps=3360 scale.trajectories_per_setting=10}
  gns: {results: paper_table_granular_push_10_trajectories, setting: scale.trajectories_per_setting=10}
  gns_inferred: {results: paper_table_granular_push_10_trajectories, setting: scale.trajectories_per_setting=10}
  nerf_dy: {results: paper_table_granular_push_10_trajectories_nerf_dy, setting: scale.trajectories_per_setting=10}
