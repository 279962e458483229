"""The hand-held sensor (SPEC §4): wire protocol, serial link with recording and
replay, simulator, stripes → patches and calibration.

- :mod:`~layeranim_rs.sensor.protocol` — frames ⇄ bytes (pure, fuzzed).
- :mod:`~layeranim_rs.sensor.link` — pyserial link, recordings, replay.
- :mod:`~layeranim_rs.sensor.simulator` — a virtual stripe sensor swept over a mesh.
- :mod:`~layeranim_rs.sensor.calibration` — σ from a scanned sphere.
"""
