# How well does the load come out of quantized encoder angles? The seed report's question,
# asked of the real graph: the four example loads (payload.example_loads in
# ros2_ws/src/irb1200_description/config/irb1200.yaml, and the 2 kg cylinder, `workpiece`)
# against four encoder steps. 16 missions:
#   .venv/bin/irb1200 sweep examples/encoder_study.yaml --out studies/encoder
# then open studies/encoder/report.html (mass and COM error against the encoder step, one
# line per load) or read studies/encoder/results.csv.
base: {controller: torque}
grid:
  encoder_quantizer.resolution_deg: [0.01, 0.05, 0.1, 0.5]
  load: [workpiece, off_axis, heavy, products]
