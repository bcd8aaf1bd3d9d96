"""Length units a model's file may be in (kept free of numpy: the CLI's parser needs them)."""

#: Millimetres per unit.
UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "ft": 304.8, "um": 0.001}
