"""The recording generator: "the real machine" for tests and bags/, never seen by the analysis.

An implementation of the spec (MODEL.md, machine.yaml, EFFECTS.md) of its own, sharing no
code with the twin: spec.py reads machine.yaml, kernel.py holds the compiled cam law, element
laws, right-hand side and RK4, effects.py the ten effects, plant.py the steady state, the
sensor and the public API (PlantConfig, simulate, steady_cycle, accelerations), bagio.py
writes a recording as a rosbag2 directory.
"""
