# SAPIEN rasterisation (the default shader): ~0.1 s per 640x480 view on 2 CPU cores (lavapipe).
shader: default
spp: 1
denoiser: none
width: 640
height: 480
fovy_deg: 58.0
near: 0.05
far: 20.0
