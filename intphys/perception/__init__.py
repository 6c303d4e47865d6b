"""Stage ``perception``: a pixelNeRF-style field trained on the multi-view images.

``stage.run``, ``data`` (the multi-view DataModule), ``encoder``, ``views`` (source-view
features), ``field``, ``renderer`` (volume rendering), ``hull`` (the silhouette test),
``module`` (the LightningModule).
"""
