# SAPIEN ray tracing, as in the paper: ~0.6 s per 640x480 view at 1 spp on 2 CPU cores.
defaults:
  - raster

shader: rt
spp: 8
denoiser: none     # oidn where SAPIEN's OIDN build runs on this machine
