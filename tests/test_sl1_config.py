"""SL1 config.ini as PrusaSlicer writes it: every key, and its default exposures."""

import configparser
import zipfile

import numpy as np

from pointslice import Model, slice_model
from pointslice.export.formats import ExportOptions, export
from pointslice.export.profiles import load_profile
from pointslice.model import revolve

# The config.ini of `prusa-slicer --export-sla --layer-height 0.05 --no-supports-enable
# --no-pad-enable lprism.stl` (PrusaSlicer-2.5.0+UNKNOWN, the Debian 12 package, run on
# 2026-12-18), keys in its order; values that do not depend on the part or the run:
PRUSASLICER_KEYS = ["action", "expTime", "expTimeFirst", "expUserProfile", "fileCreationTimestamp", "hollow",
                    "jobDir", "layerHeight", "materialName", "numFade", "numFast", "numSlow", "printProfile",
                    "printTime", "printerModel", "printerProfile", "printerVariant", "prusaSlicerVersion",
                    "usedMaterial"]
PRUSASLICER_DEFAULTS = {"action": "print", "expTime": "10", "expTimeFirst": "15", "expUserProfile": "0",
                        "hollow": "0", "numFade": "10", "numSlow": "0"}


def test_config_ini_has_prusaslicers_keys_and_exposures(tmp_path):
    lin = np.array([0, 0, 1, 1], float)
    m = Model([revolve([[5, 0], [5, 1]], [1, 1], lin, 1, "side"), revolve([[0, 0], [5, 0]], [1, 1], lin, 1, "b"),
               revolve([[5, 1], [0, 1]], [1, 1], lin, 1, "t")], source="disk")
    prof = load_profile("prusa-sl1")
    r = slice_model(m, layer_height=prof.layer_height, epsilon=0.05, jobs=1)
    (path,) = export(r, tmp_path, ["sl1"], ExportOptions(prof))["sl1"]
    with zipfile.ZipFile(path) as z:
        text = z.read("config.ini").decode()
    keys = [line.split(" = ", 1)[0] for line in text.splitlines() if line]
    assert keys == PRUSASLICER_KEYS
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.optionxform = str
    cfg.read_string("[x]\n" + text)
    got = dict(cfg["x"])
    for k, v in PRUSASLICER_DEFAULTS.items():
        assert got[k] == v, k
    assert got["printerModel"] == prof.printer_model
    assert float(got["layerHeight"]) == prof.layer_height
    assert int(got["numFast"]) == len(r.layers)

