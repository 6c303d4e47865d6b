# @package _global_
# The GNS-style network (conf/baseline/gns.yaml: 5 past velocities, 10 message-passing
# steps, latent 128) trained like ours: on the inferred point clouds, without
# correspondence, with this scale's losses (Chamfer + spacing, + EMD at small scale).
# It isolates the network from the data: same data and losses as ours, GNS's depth.
baseline:
  name: gns_inferred
dynamics:
  n_history: 5
  network:
    hidden: 128
    steps: 10
    layer_norm: true
    # Trained from rest on burn-in windows (GranularPush), the untrained 10-step network
    # sent every validation rollout to the scene bounds, where the position clamp and the
    # feature clip pass no gradient: training never left that state (late Chamfer 0.52 m
    # against copy-last's 0.048 from step 243 on; docs/dynamics.md, "gns_inferred").
    # Starting at zero output, it starts at rest.
    zero_init_output: true
