name: pixelnerf
