"""The NeRF-dy baseline (Li et al. 2021): latent dynamics learned from images.

An encoder maps the multi-view images of a frame to one latent vector, a NeRF decoder
conditioned on that latent renders the frame (colour and mask class), and an
action-conditioned forward model steps the latent. Its rollouts are scored like ours:
each predicted latent is decoded on the read-out grid and turned into a labelled cloud
(threshold, labels, FPS). ``model`` holds the networks, ``readout`` the decoding to
points, ``train`` the two training phases, ``stage`` the dynamics-stage entry point.
"""
