"""The full-factorial trial list, its ids, and one RNG stream per trial."""

from __future__ import annotations

import numpy as np

from dsest.ingest.synth.config import merge
from dsest.ingest.synth.preset import hman
from dsest.ingest.synth.protocol import trial_id, trial_specs, trial_streams
from dsest.ingest.synth.simulator import realise


def test_paper_protocol_has_160_sorted_unique_trials():
    specs = trial_specs(hman())
    ids = [s.trial_id for s in specs]
    assert len(specs) == 160 and len(set(ids)) == 160
    assert ids == sorted(ids)
    assert ids[0] == "x-k060-d000-r00" and ids[-1] == "y-k120-d320-r09"
    cells = {(s.axis, s.k0_nominal, s.delay_s) for s in specs}
    assert len(cells) == 16
    # sorted ids are also numeric order within an axis
    x = [s for s in specs if s.axis == "x"]
    assert [(s.k0_nominal, s.delay_s, s.repeat) for s in x] == sorted(
        (s.k0_nominal, s.delay_s, s.repeat) for s in x
    )


def test_ids_are_readable_and_handle_fractions_and_widths():
    assert trial_id("y", 60.0, 0.08, 3) == "y-k060-d080-r03"
    assert trial_id("x", 60.5, 0.0805, 0) == "x-k060.5-d080.5-r00"
    c = merge(
        hman(),
        {
            "protocol": {
                "k0": [5.0, 1500.0],
                "delays_s": [0.0, 1.5],
                "repeats": 120,
                "axes": ["x"],
            },
            "duration_s": 10.0,
        },
    )
    ids = [s.trial_id for s in trial_specs(c)]
    assert "x-k0005-d0000-r000" in ids and "x-k1500-d1500-r119" in ids
    assert ids == sorted(ids)


def test_streams_depend_only_on_seed_and_trial_id():
    a = trial_streams(0, "x-k060-d080-r00").plant.standard_normal(5)
    b = trial_streams(0, "x-k060-d080-r00").plant.standard_normal(5)
    c = trial_streams(1, "x-k060-d080-r00").plant.standard_normal(5)
    d = trial_streams(0, "x-k060-d080-r01").plant.standard_normal(5)
    e = trial_streams(0, "x-k060-d080-r00").sensors.standard_normal(5)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, d) and not np.allclose(a, e)


def test_repeats_realise_different_stiffness_and_friction():
    c = hman()
    specs = [
        s for s in trial_specs(c) if s.axis == "y" and s.k0_nominal == 60.0 and s.delay_s == 0.0
    ]
    draws = [realise(c, s) for s in specs]
    k0 = np.array([d.k0_true for d in draws])
    fc = np.array([d.coulomb2 for d in draws])
    assert len(np.unique(k0)) == 10 and len(np.unique(fc)) == 10
    # centred on the nominal values with the configured relative spread
    assert abs(np.median(k0) / 60.0 - 1) < 0.05 and 0.005 < np.std(np.log(k0)) < 0.08
    assert abs(np.median(fc) / c.axis["y"].coulomb2 - 1) < 0.3


def test_realised_values_do_not_depend_on_the_rest_of_the_protocol():
    full = hman()
    small = merge(
        full, {"protocol": {"axes": ["y"], "k0": [60.0], "delays_s": [0.32], "repeats": 3}}
    )
    spec_small = trial_specs(small)[2]
    spec_full = next(s for s in trial_specs(full) if s.trial_id == spec_small.trial_id)
    assert realise(small, spec_small) == realise(full, spec_full)
    # a protocol whose ids are padded wider still draws the same for the same trial
    wide = merge(
        full, {"protocol": {"axes": ["y"], "k0": [60.0, 1500.0], "delays_s": [0.32], "repeats": 3}}
    )
    spec_wide = next(s for s in trial_specs(wide) if s.k0_nominal == 60.0 and s.repeat == 2)
    assert spec_wide.trial_id != spec_small.trial_id
    assert realise(wide, spec_wide) == realise(small, spec_small)


def test_ideal_realises_the_nominal_values():
    c = merge(hman(), {"ideal": True})
    r = realise(c, trial_specs(c)[5])
    assert r.k0_true == trial_specs(c)[5].k0_nominal and r.coulomb1 == r.coulomb2 == 0.0
