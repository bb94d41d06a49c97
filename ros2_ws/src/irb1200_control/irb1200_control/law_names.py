"""The control laws' names (laws.py has the laws): what a goal may name, known without
loading the laws' model."""

LAWS = ("angle", "rate", "torque", "hybrid")
