"""Printer profiles: TOML files (or built-in names) with what the exporters need.

Every field is checked for its type and range when a profile is made (from a file, a built-in
or ``--pixel-size``/``--extrusion-width``), so a bad value is one line naming the key, before
the slicing starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import tomllib

from ..errors import ParameterError

#: A profile file larger than this is not a profile (and is not read whole).
MAX_PROFILE_BYTES = 1 << 20

#: Longest start/end G-code block accepted.
MAX_GCODE_BLOCK = 100_000


@dataclass(frozen=True)
class Profile:
    """A printer. Lengths in mm, temperatures in degrees C, speeds in mm/s, times in s.

    ``layer_height`` and ``epsilon`` are the slicing defaults when the command line does not
    give them. G-code: the part is centred on the bed (``bed_center``, default the middle of
    ``build_volume``); the first layer is ``first_layer_height`` thick; travels longer than
    ``retract_before_travel`` retract ``retract_length`` and lift ``retract_lift``;
    ``bottom_solid_layers``/``top_solid_layers`` layers under and over every skin are solid.
    With ``arcs`` (for firmware that takes G2/G3: Marlin 2 with ARC_SUPPORT, Prusa, Klipper,
    RepRapFirmware) the walls are arcs and lines fitted to the offsets of the exact curves
    within ``arc_tolerance`` x eps (see ``gcode.wall_tolerances`` for its shares);
    without, lines within the same tolerance, long where straight and short where curved.
    """

    name: str = "generic-fdm"
    layer_height: float = 0.1
    epsilon: float = 0.05
    # resin (SL1, PNG masks)
    pixel_size: float = 0.05
    display_pixels: tuple = (2560, 1440)
    display_size: tuple = (120.96, 68.04)
    # PrusaSlicer 2.5's defaults (its config.ini: expTime = 10, expTimeFirst = 15, numFade = 10)
    exposure_time: float = 10.0
    exposure_time_first: float = 15.0
    fade_layers: int = 10
    printer_model: str = "SL1"
    # as PrusaSlicer's printer settings: the display's orientation and mirroring
    display_orientation: str = "landscape"
    display_mirror_x: bool = False
    display_mirror_y: bool = False
    # masks' edge pixels grey by covered fraction (False: binary, lit where the centre is inside)
    antialias: bool = True
    # FDM (G-code)
    build_volume: tuple = (250.0, 210.0, 210.0)
    bed_center: tuple | None = None
    nozzle_diameter: float = 0.4
    extrusion_width: float = 0.45
    filament_diameter: float = 1.75
    first_layer_height: float = 0.2
    perimeters: int = 2
    top_solid_layers: int = 5
    bottom_solid_layers: int = 4
    infill_density: float = 0.2
    nozzle_temperature: float = 215.0
    bed_temperature: float = 60.0
    print_speed: float = 40.0
    external_perimeter_speed: float = 25.0
    solid_infill_speed: float = 40.0
    first_layer_speed: float = 20.0
    travel_speed: float = 150.0
    retract_length: float = 0.8
    retract_speed: float = 35.0
    retract_lift: float = 0.2
    retract_before_travel: float = 2.0
    fan_speed: float = 100.0
    arcs: bool = True
    arc_tolerance: float = 0.1
    disable_fan_first_layers: int = 1
    start_gcode: str = "G28 ; home\nG90 ; absolute\nM83 ; relative extrusion\n"
    end_gcode: str = "M104 S0\nM140 S0\nG28 X0\nM84\n"
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        validate(self.__dict__, f"profile {self.name!r}")
        for k in ("display_pixels", "display_size", "build_volume", "bed_center"):
            v = getattr(self, k)
            if v is not None:
                object.__setattr__(self, k, tuple(v))

    @property
    def bed_centre(self):
        """(x, y) of the bed's centre, mm."""
        return tuple(self.bed_center) if self.bed_center is not None else (self.build_volume[0] / 2, self.build_volume[1] / 2)


# key -> (kind, low, high): the allowed type and closed range (None: unbounded).
# ``low_open`` kinds exclude the lower bound ("positive").
_REAL, _POS, _INT, _TEXT, _GCODE, _BOOL = "number", "positive number", "integer", "text", "G-code text", "true or false"
ORIENTATIONS = ("landscape", "portrait")
RULES = {
    "name": (_TEXT, None, None),
    "layer_height": (_POS, None, 10.0),
    "epsilon": (_POS, None, 10.0),
    "pixel_size": (_POS, None, 10.0),
    "exposure_time": (_REAL, 0.0, 3600.0),
    "exposure_time_first": (_REAL, 0.0, 3600.0),
    "fade_layers": (_INT, 0, 10_000),
    "printer_model": (_TEXT, None, None),
    "display_orientation": (_TEXT, None, None),
    "display_mirror_x": (_BOOL, None, None),
    "display_mirror_y": (_BOOL, None, None),
    "antialias": (_BOOL, None, None),
    "nozzle_diameter": (_POS, 0.05, 5.0),
    "extrusion_width": (_POS, None, 10.0),
    "filament_diameter": (_POS, 0.1, 10.0),
    "first_layer_height": (_POS, None, 10.0),
    "perimeters": (_INT, 0, 100),
    "top_solid_layers": (_INT, 0, 1000),
    "bottom_solid_layers": (_INT, 0, 1000),
    "infill_density": (_REAL, 0.0, 1.0),
    "nozzle_temperature": (_REAL, 0.0, 500.0),
    "bed_temperature": (_REAL, 0.0, 200.0),
    "print_speed": (_POS, None, 1000.0),
    "external_perimeter_speed": (_POS, None, 1000.0),
    "solid_infill_speed": (_POS, None, 1000.0),
    "first_layer_speed": (_POS, None, 1000.0),
    "travel_speed": (_POS, None, 2000.0),
    "retract_length": (_REAL, 0.0, 50.0),
    "retract_speed": (_POS, None, 1000.0),
    "retract_lift": (_REAL, 0.0, 10.0),
    "retract_before_travel": (_REAL, 0.0, 1000.0),
    "fan_speed": (_REAL, 0.0, 100.0),
    "arcs": (_BOOL, None, None),
    "arc_tolerance": (_POS, None, 10.0),
    "disable_fan_first_layers": (_INT, 0, 1_000_000),
    "start_gcode": (_GCODE, None, None),
    "end_gcode": (_GCODE, None, None),
}
#: key -> (length, element kind, low, high, element bound)
VECTORS = {
    "display_pixels": (2, _INT, 1, 100_000),
    "display_size": (2, _POS, None, 10_000.0),
    "build_volume": (3, _POS, None, 100_000.0),
    "bed_center": (2, _REAL, -100_000.0, 100_000.0),
}


def _bad(where, key, what, v):
    return ParameterError(f"{where}: {key.replace('_', '-')} must be {what}, got {v!r}"[:300])


def _scalar(where, key, v, kind, lo, hi):
    if kind == _BOOL:
        if not isinstance(v, bool):
            raise _bad(where, key, kind, v)
        return
    if kind in (_TEXT, _GCODE):
        if not isinstance(v, str):
            raise _bad(where, key, kind, v)
        if kind == _GCODE and len(v) > MAX_GCODE_BLOCK:
            raise _bad(where, key, f"at most {MAX_GCODE_BLOCK} characters of {kind}", f"{len(v)} characters")
        return
    if kind == _INT:
        if isinstance(v, bool) or not isinstance(v, int):
            raise _bad(where, key, "an integer", v)
    elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _bad(where, key, "a finite number", v)
    if kind == _POS and not v > 0:
        raise _bad(where, key, "positive", v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _bad(where, key, f"between {lo if lo is not None else 0:g} and {hi:g}", v)


def validate(data: dict, where: str):
    """Check every known key of ``data`` for type and range; the first bad one raises a
    :class:`ParameterError` naming ``where`` and the key."""
    for key, (kind, lo, hi) in RULES.items():
        if key in data:
            _scalar(where, key, data[key], kind, lo, hi)
    for key, (n, kind, lo, hi) in VECTORS.items():
        v = data.get(key)
        if v is None and key == "bed_center":
            continue
        if key not in data:
            continue
        if not isinstance(v, (tuple, list)) or len(v) != n:
            raise _bad(where, key, f"a list of {n} {kind}s", v)
        for x in v:
            _scalar(where, key, x, kind, lo, hi)
    if "extrusion_width" in data and "nozzle_diameter" in data:
        w, d = data["extrusion_width"], data["nozzle_diameter"]
        # outside this range the nozzle cannot lay such a bead (and a tiny width would plan
        # millions of loops per layer)
        if not 0.5 * d <= w <= 4 * d:
            raise _bad(where, "extrusion_width", f"between 0.5 and 4 nozzle diameters ({0.5 * d:g} to {4 * d:g} mm)", w)
    if data.get("display_orientation", "landscape") not in ORIENTATIONS:
        raise _bad(where, "display_orientation", " or ".join(ORIENTATIONS), data["display_orientation"])
    if "extra" in data and not isinstance(data["extra"], dict):
        raise _bad(where, "extra", "a table", data["extra"])


BUILTIN = {
    "generic-fdm": Profile(),
    "prusa-mk3s": Profile(name="prusa-mk3s", layer_height=0.1, epsilon=0.05, build_volume=(250.0, 210.0, 210.0),
                          first_layer_height=0.2, retract_length=0.8, retract_lift=0.4,
                          start_gcode="M862.3 P \"MK3S\"\nG28 W\nG80\nG90\nM83\nG92 E0\n",
                          end_gcode="M104 S0\nM140 S0\nM107\nG1 X0 Y200 F3000\nM84\n"),
    "prusa-sl1": Profile(name="prusa-sl1", layer_height=0.05, epsilon=0.05, pixel_size=0.04725,
                         display_pixels=(2560, 1440), display_size=(120.96, 68.04), printer_model="SL1",
                         display_orientation="portrait", display_mirror_x=True, display_mirror_y=False),
    # a large-format MSLA printer (192 x 120 mm display) at 0.05 mm pixels
    "msla-192x120": Profile(name="msla-192x120", layer_height=0.05, epsilon=0.05, pixel_size=0.05,
                            display_pixels=(3840, 2400), display_size=(192.0, 120.0), printer_model="MSLA"),
}


def _read_profile(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_PROFILE_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the profile ({exc.strerror or exc})") from None
    if len(raw) > MAX_PROFILE_BYTES:
        raise ParameterError(f"{path}: larger than {MAX_PROFILE_BYTES >> 10} KiB, not a printer profile")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: not a valid TOML profile ({exc})") from None


def load_profile(spec: str | None) -> Profile:
    """A built-in profile by name, or a TOML file's (keys as :class:`Profile`'s fields)."""
    if spec is None:
        return BUILTIN["generic-fdm"]
    if spec in BUILTIN:
        return BUILTIN[spec]
    path = Path(spec)
    if not path.is_file():
        raise ParameterError(f"--profile: {spec!r} is neither a file nor a built-in profile ({', '.join(BUILTIN)})")
    data = _read_profile(path)
    known = {f.name for f in fields(Profile)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ParameterError(f"{path}: unknown profile keys {unknown}; valid: {', '.join(sorted(known - {'extra'}))}")
    data = {"name": path.stem, **data}
    validate({**Profile().__dict__, **data}, str(path))
    return Profile(**data)


def with_overrides(profile: Profile, **values) -> Profile:
    """``profile`` with the given fields replaced (None: keep), checked like a file's."""
    from dataclasses import replace

    values = {k: v for k, v in values.items() if v is not None}
    if not values:
        return profile
    validate({**profile.__dict__, **values}, "--" + "/--".join(k.replace("_", "-") for k in values))
    return replace(profile, **values)
