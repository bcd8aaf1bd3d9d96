"""Printer profiles: TOML files (or built-in names) with what the exporters need."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import tomllib

from ..errors import ParameterError


@dataclass(frozen=True)
class Profile:
    """A printer. Lengths in mm, temperatures in degrees C, speeds in mm/s, times in s."""

    name: str = "generic-fdm"
    layer_height: float = 0.1
    epsilon: float = 0.05
    # resin (SL1, PNG masks)
    pixel_size: float = 0.05
    display_pixels: tuple = (2560, 1440)
    display_size: tuple = (120.96, 68.04)
    exposure_time: float = 8.0
    exposure_time_first: float = 35.0
    fade_layers: int = 10
    # FDM (G-code)
    build_volume: tuple = (250.0, 210.0, 210.0)
    nozzle_diameter: float = 0.4
    extrusion_width: float = 0.45
    filament_diameter: float = 1.75
    perimeters: int = 2
    infill_density: float = 0.2
    nozzle_temperature: float = 215.0
    bed_temperature: float = 60.0
    print_speed: float = 40.0
    travel_speed: float = 150.0
    start_gcode: str = "G28 ; home\nG90 ; absolute\nM83 ; relative extrusion\n"
    end_gcode: str = "M104 S0\nM140 S0\nG28 X0\nM84\n"
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("pixel_size", "extrusion_width", "nozzle_diameter", "filament_diameter", "layer_height", "epsilon"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ParameterError(f"profile {self.name!r}: {name.replace('_', '-')} must be positive, got {v!r}")
        if not 0 <= self.infill_density <= 1:
            raise ParameterError(f"profile {self.name!r}: infill-density must be between 0 and 1, got {self.infill_density}")


BUILTIN = {
    "generic-fdm": Profile(),
    "prusa-mk3s": Profile(name="prusa-mk3s", layer_height=0.1, epsilon=0.05, build_volume=(250.0, 210.0, 210.0),
                          start_gcode="M862.3 P \"MK3S\"\nG28 W\nG80\nG90\nM83\nG92 E0\n",
                          end_gcode="M104 S0\nM140 S0\nM107\nG1 X0 Y200 F3000\nM84\n"),
    "prusa-sl1": Profile(name="prusa-sl1", layer_height=0.05, epsilon=0.05, pixel_size=0.04725,
                         display_pixels=(2560, 1440), display_size=(120.96, 68.04)),
    # a large-format MSLA printer (192 x 120 mm display) at 0.05 mm pixels
    "msla-192x120": Profile(name="msla-192x120", layer_height=0.05, epsilon=0.05, pixel_size=0.05,
                            display_pixels=(3840, 2400), display_size=(192.0, 120.0)),
}


def load_profile(spec: str | None) -> Profile:
    """A built-in profile by name, or a TOML file's (keys as :class:`Profile`'s fields)."""
    if spec is None:
        return BUILTIN["generic-fdm"]
    if spec in BUILTIN:
        return BUILTIN[spec]
    path = Path(spec)
    if not path.is_file():
        raise ParameterError(f"--profile: {spec!r} is neither a file nor a built-in profile ({', '.join(BUILTIN)})")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: not a valid TOML profile ({exc})") from None
    known = {f.name for f in fields(Profile)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ParameterError(f"{path}: unknown profile keys {unknown}; valid: {', '.join(sorted(known - {'extra'}))}")
    for k in ("display_pixels", "display_size", "build_volume"):
        if k in data:
            data[k] = tuple(data[k])
    return Profile(**{"name": path.stem, **data})
