# Copy-last baseline: every future frame is the start cloud. Nothing is trained
# (intphys.dynamics.copy_last); the learned dynamics must beat it.
name: copy_last
