# Laptop / CI: one CPU process.
defaults:
  - default

accelerator: cpu
devices: 1
