"""The export driver reports one progress count across every file set."""

import numpy as np

from pointslice import Model, slice_model
from pointslice.export.formats import ExportOptions
from pointslice.export.profiles import load_profile
from pointslice.model import revolve


def test_one_progress_count_across_the_exports(tmp_path):
    from pointslice.export.formats import write_outputs

    lin = np.array([0, 0, 1, 1], float)
    m = Model([revolve([[5, 0], [5, 1]], [1, 1], lin, 1, "side")], source="ring")
    r = slice_model(m, layer_height=0.2, epsilon=0.05, jobs=1)
    calls = []
    write_outputs(r, tmp_path, ["cli", "svg", "gcode"], ExportOptions(load_profile(None)),
                  progress=lambda done, total, label: calls.append((done, total, label)))
    whole = [c for c in calls if c[0] == int(c[0])]
    assert whole == [(0, 4, "json"), (1, 4, "cli"), (2, 4, "svg"), (3, 4, "gcode"), (4, 4, "done")]
    # within each layer-by-layer format the bar moves too: fractional counts between its
    # start and the next one's, increasing, labelled with the format
    done = [c[0] for c in calls]
    assert done == sorted(done) and all(t == 4 for _, t, _ in calls)
    for k, name in enumerate(["cli", "svg", "gcode"], start=1):
        inside = [d for d, _, label in calls if k < d < k + 1]
        assert inside and all(label == name for d, _, label in calls if k < d < k + 1)
