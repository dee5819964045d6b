"""The bayes confidence on the validation plant: in [0, 1], and calibrated on a small suite."""

import numpy as np
import pytest

from gearcan import sim
from gearcan.bench import metrics as M
from gearcan.bench.runner import inputs_from_run, score
from gearcan.config.vehicle import DEFAULT_VEHICLE, load_vehicle
from gearcan.core.registry import make_estimator


@pytest.mark.parametrize("method", ["bayes", "bayes-fast"])
def test_confidence_is_calibrated_on_a_small_suite(method):
    vehicle = load_vehicle(DEFAULT_VEHICLE)
    conf, correct = [], []
    for name in ("paper-launch", "downshift-5-1", "sharp-brake-engage", "coast-neutral"):
        run = sim.simulate(name, seed=0)
        est = make_estimator(method, vehicle).run(inputs_from_run(run, vehicle))
        assert ((est.confidence >= 0) & (est.confidence <= 1)).all()
        m = score(run, est)
        conf.append(m.confidence)
        correct.append(m.correct)
    curve = M.calibration_curve(np.concatenate(conf), np.concatenate(correct))
    assert curve["samples"] > 3000
    assert curve["ece"] <= 0.10
    # where it is confident it is right about as often as it says
    top = [b for b in curve["bins"] if b["lo"] >= 0.9 and b["n"] > 100]
    assert top and all(abs(b["accuracy"] - b["confidence"]) <= 0.08 for b in top)
