"""ROC: sweeping the CFAR design Pfa trades detections for false alarms on a noisy synthetic image."""

import numpy as np

from gprsar.image import Image3D
from gprsar.metrics.roc import roc_curve
from gprsar.scene import Target


def test_roc_on_targets_in_noise():
    rng = np.random.default_rng(5)
    x = np.round(0.05 * np.arange(91), 6)
    y = np.round(0.05 * np.arange(121), 6)
    z = np.round(-0.01 * np.arange(6), 6)
    data = (rng.standard_normal((91, 121, 6)) + 1j * rng.standard_normal((91, 121, 6))).astype(np.complex64)
    targets = [Target(label=f"t{i}", shape="disk", x=xx, y=yy, depth=0.02, diameter=0.1, height=0.01)
               for i, (xx, yy) in enumerate([(1.0, 1.0), (3.0, 2.5), (2.0, 5.0)])]
    amps = [12.0, 8.0, 4.0]  # the weakest one is only found at a loose threshold
    for t, a in zip(targets, amps):
        data[int(round(t.x / 0.05)), int(round(t.y / 0.05)), 2:4] += a
    img = Image3D(x=x, y=y, z=z, data=data)
    roc = roc_curve(img, targets, [1e-1, 1e-6, 1e-3], guard=2, train=4, tolerance=0.05, area=(0, 4.5, 0, 6.0))
    assert [r["pfa"] for r in roc] == [1e-6, 1e-3, 1e-1]
    assert roc[0]["false_alarms_per_m2"] <= roc[1]["false_alarms_per_m2"] < roc[2]["false_alarms_per_m2"]
    assert roc[0]["pd"] >= 2 / 3 and roc[0]["false_alarms"] <= 2
    assert roc[2]["false_alarms"] > 50  # 0.1 of 65k cells fire, in many clusters
    assert all(set(r) >= {"pfa", "pd", "false_alarms_per_m2"} for r in roc)
