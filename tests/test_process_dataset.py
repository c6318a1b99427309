"""`process`: dataset.h5 in, image.h5 / detections.json / metrics.json / figures out; clear user errors."""

import json

import h5py
import numpy as np
import pytest
from helpers_chain_synth import two_channel_flight

from gprsar.chain.pipeline import ChainConfig
from gprsar.detect import DetectionConfig
from gprsar.io.dataset import write_dataset
from gprsar.io.image import read_chain_config, read_image
from gprsar.metrics.scoring import ScoringConfig
from gprsar.process_dataset import process_dataset
from gprsar.scene import Scene, SoilLayer, Target
from scenarios.process import main, parser

TGT = Target(label="disk", shape="disk", x=0.72, y=1.23, depth=0.15, diameter=0.02, height=0.0)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    rec = two_channel_flight([(TGT.x, TGT.y, -TGT.depth, 1.0)], seed=5)
    d = tmp_path_factory.mktemp("ds")
    with_truth = d / "flight.h5"
    rec.truth = {"targets": (TGT,), "scene": Scene(layers=(SoilLayer(eps_r=4.0),), targets=(TGT,))}
    write_dataset(with_truth, rec)
    rec.truth = None
    bare = d / "bare.h5"
    write_dataset(bare, rec)
    return with_truth, bare


def test_process_writes_image_detections_and_metrics(dataset, tmp_path):
    s = process_dataset(dataset[0], tmp_path, chain={"method": "psm", "coreg": True})
    with h5py.File(tmp_path / "image.h5") as f:
        x, y, z, mag = f["x"][()], f["y"][()], f["z"][()], f["magnitude"][()]
        assert mag.shape == (x.size, y.size, z.size) and mag.dtype == np.float32
        assert f.attrs["eps_r"] == 4.0 and f.attrs["method"] == "psm"
    i = np.unravel_index(np.argmax(mag), mag.shape)
    assert abs(x[i[0]] - TGT.x) <= 0.05 and abs(y[i[1]] - TGT.y) <= 0.05 and abs(z[i[2]] + TGT.depth) <= 0.011
    dets = json.loads((tmp_path / "detections.json").read_text())
    assert dets and {"x", "y", "z", "score"} <= set(dets[0])
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["pd"] == 1.0 and m["pscr_db"]["psm"]["disk"] > 10
    assert s["eps_r"] == 4.0 and "metrics.json" in s["files"]
    assert not list(tmp_path.glob("*.png"))  # the library writes data; figures are the CLI's


def test_defaults_are_the_component_dataclasses(dataset, tmp_path):
    s = process_dataset(dataset[0], tmp_path)
    assert s["chain_config"] == json.loads(json.dumps(dict(vars(ChainConfig(eps_r=4.0)))))
    assert s["detection_config"] == vars(DetectionConfig()) and s["scoring_config"] == vars(ScoringConfig())
    assert s["metrics"]["tolerance_m"] == ScoringConfig().match_tolerance
    args = parser().parse_args(["--dataset", "d", "--out", "o"])
    assert (args.pfa, args.guard, args.train, args.min_voxels) == tuple(vars(DetectionConfig()).values())
    assert (args.match_tolerance, args.clutter_region) == tuple(vars(ScoringConfig()).values())
    # chain flags left out fall through to ChainConfig's defaults
    assert args.method is None and args.coreg is None and args.dxy is None


def test_recorded_config_reproduces_the_image(dataset, tmp_path):
    opts = {"method": "psm", "dxy": 0.04, "z_min": -0.3, "svd_components": 1, "interp_max_gap": 0.2}
    process_dataset(dataset[0], tmp_path / "a", chain=opts)
    rec = read_chain_config(tmp_path / "a" / "image.h5")
    assert ChainConfig(**rec) == ChainConfig(eps_r=4.0, **opts)
    assert main(["--dataset", str(dataset[0]), "--out", str(tmp_path / "b"), "--config",
                 str(tmp_path / "a" / "image.h5"), "--no-figures"]) == 0
    a, b = read_image(tmp_path / "a" / "image.h5"), read_image(tmp_path / "b" / "image.h5")
    assert np.array_equal(a.data, b.data) and np.array_equal(a.mask, b.mask) and a.data.shape[2] == 31


def test_eps_r_required_without_truth(dataset, tmp_path):
    with pytest.raises(ValueError, match="eps_r not in dataset: pass EPS_R="):
        process_dataset(dataset[1], tmp_path)
    s = process_dataset(dataset[1], tmp_path, chain={"eps_r": 4.0, "z_min": -0.3, "svd_components": 0})
    assert "metrics" not in s and s["image_shape"][2] == 31


def test_cli_exit_codes_and_figures(dataset, tmp_path, capsys):
    assert main(["--dataset", str(tmp_path / "missing.h5"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: dataset not found") and err.count("\n") == 1
    assert main(["--dataset", str(dataset[1]), "--out", str(tmp_path)]) == 2
    assert "EPS_R" in capsys.readouterr().err
    assert main(["--dataset", str(dataset[1]), "--out", str(tmp_path), "--eps-r", "4", "--set", "bogus=1"]) == 2
    assert "unknown chain option" in capsys.readouterr().err
    assert main(["--dataset", str(dataset[1]), "--out", str(tmp_path), "--config", str(tmp_path / "no.h5")]) == 2
    assert "image file not found" in capsys.readouterr().err
    assert main(["--dataset", str(dataset[0]), "--out", str(tmp_path / "o"), "--dxy", "0.05"]) == 0
    assert (tmp_path / "o" / "image.h5").is_file()
    for name in ("horizontal_cuts.png", "vertical_cut.png", "detections.png"):
        assert (tmp_path / "o" / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
