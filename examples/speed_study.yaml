# The production cycle against its speed override: two parts per run, the free-space segments
# time-optimal at each speed scale (irb1200 mission --parts 2 --speed-scale S). The study's
# page plots parts per hour, the tracking error, the polishing force and the peak torque
# against the speed scale.
#   irb1200 sweep examples/speed_study.yaml --out runs/speed_study --workers 2
base: {parts: 2}
grid:
  speed_scale: [0.25, 0.5, 0.75, 1.0]
